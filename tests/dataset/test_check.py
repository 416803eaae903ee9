"""`demotape check` on a corpus of faults written from a real recording: each fault is found where it was put,
the clean recording is clean, and `--fix-suggest`'s edits make the faulty one clean."""

from __future__ import annotations

import dataclasses
import json
import shlex
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from demotape.cli import main
from demotape.dataset import SliceConfig, slice_sessions
from demotape.dataset.check import check, fix_commands
from demotape.recorder import RecordConfig, RecorderError, RecordResult, record_session, ros2, topics
from demotape.recorder import session as session_module
from demotape.recorder.config import CheckConfig
from demotape.recorder.curate import session_demos
from demotape.robot import Command, TeacherSource, Twist

# (topic, index within the topic, log time, message) -> list of (log time, CDR bytes); [] drops the message.
Fault = Callable[[str, int, int, Any], list[tuple[int, bytes]] | None]
SEC = 1_000_000_000


def rewrite(
    src: Path, dst: Path, fault: Fault, metadata: Callable[[str, dict[str, str]], dict[str, str]] | None = None
) -> Path:
    """Copies every record of `src` into `dst` (schemas, channels, metadata, attachments), passing each message
    through `fault` (None keeps it as it is) and each metadata record's (name, values) through `metadata`."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="test-faults")
        schema_ids = {s.id: writer.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
        channel_ids = {
            c.id: writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata)
            for c in summary.channels.values()
        }
        for record in reader.iter_metadata():
            values = dict(record.metadata)
            writer.add_metadata(record.name, values if metadata is None else metadata(record.name, values))
        counts: dict[str, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            k = counts.get(channel.topic, 0)
            counts[channel.topic] = k + 1
            decoded = ros2.deserialize(message.data, schema.name) if schema is not None else None
            replaced = fault(channel.topic, k, message.log_time, decoded)
            for log_time, data in [(message.log_time, message.data)] if replaced is None else replaced:
                writer.add_message(channel_ids[channel.id], log_time, data, log_time)
        writer.finish()
    return dst


@pytest.fixture(scope="module")
def clean(session: RecordResult) -> Path:
    return session.path


@pytest.fixture(scope="module")
def demos(clean: Path) -> Any:
    info = session_demos(clean)
    assert len(info.starts) == 2
    return info


def _inside(t: int, demos: Any, demo: int, a: float, b: float | None = None) -> bool:
    """Whether log time t lies from a to b seconds after the demo's start (b None: to its end)."""
    start = int(demos.starts[demo])
    end = int(demos.ends[demo]) if b is None else start + round(b * SEC)
    return start + round(a * SEC) <= t < end  # integers: a float cannot hold a stamp to the nanosecond


def _image(msg: Any, stamp: int | None = None, data: bytes | None = None) -> bytes:
    s = ros2.stamp_ns(msg, 0) if stamp is None else stamp
    return ros2.compressed_image(s, topics.CAMERA_FRAME, msg.data.tobytes() if data is None else data)


def _frozen(demos: Any, a: float = 1.0, b: float = 2.0) -> Fault:
    held: dict[str, bytes] = {}

    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        if topic != topics.IMAGE.name or not _inside(t, demos, 0, a, b):
            return None
        held.setdefault("jpeg", msg.data.tobytes())  # one frame repeated for 1 s while the arm moves
        return [(t, _image(msg, data=held["jpeg"]))]

    return fault


def _sag(demos: Any) -> Fault:
    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        drop = topic == topics.IMAGE.name and _inside(t, demos, 0, 1.0, 3.0) and k % 2 == 1
        return [] if drop else None  # 15 Hz for 2 s

    return fault


def _backwards(demos: Any) -> Fault:
    k0: dict[str, int] = {}

    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        if topic != topics.IMAGE.name or not _inside(t, demos, 1, 1.0, 9.0):
            return None
        k0.setdefault("k", k)
        if k == k0["k"]:  # this frame's header stamp jumps 0.1 s into the past
            return [(t, _image(msg, stamp=ros2.stamp_ns(msg, t) - SEC // 10))]
        return None

    return fault


def _pairing(demos: Any) -> Fault:
    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        return [] if topic == topics.TELEOP_TWIST.name and _inside(t, demos, 0, 1.0, 1.5) else None

    return fault


def _idle(demos: Any) -> Fault:
    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        if topic == topics.TELEOP_TWIST.name and _inside(t, demos, 1, 0.0):
            return [(t, ros2.twist_stamped(t, topics.EE_FRAME, Twist()))]  # button on, stick at rest
        return None

    return fault


class WrongWayTeacher(TeacherSource):
    """The scripted teacher, whose first demo's stick is pushed the wrong way (the teacher's command negated)
    for 2 s, after which the button is released: a real recording of a wrong-way demo."""

    def __init__(self, teacher: Any) -> None:
        super().__init__(teacher)
        self.demo, self.was_on, self.ticks = -1, False, 0

    def act(self, obs: Any) -> Command:
        command = super().act(obs)
        if command.recording and not self.was_on:
            self.demo += 1
        self.was_on = command.recording
        if not command.recording or self.demo != 0:
            return command
        self.ticks += 1
        if self.ticks > 60:
            return command._replace(recording=False)
        return command._replace(teleop=Twist.from_array(-np.asarray(command.teleop)), disturbance=Twist())


def _wrong_way_session(out: Path) -> Path:
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(session_module, "TeacherSource", WrongWayTeacher)
        return record_session(RecordConfig(out_dir=out, minutes=40 / 60, seed=1)).path


@pytest.fixture(scope="module")
def corpus(clean: Path, demos: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("faults")
    faults = {
        "frozen": _frozen(demos),
        "rate_sag": _sag(demos),
        "stamps_backwards": _backwards(demos),
        "pairing": _pairing(demos),
        "idle_demo": _idle(demos),
    }
    corpus = {name: rewrite(clean, out / f"{name}.mcap", fault) for name, fault in faults.items()}
    return {**corpus, "wrong_way": _wrong_way_session(out / "recorded")}


def test_a_clean_recording_is_clean(clean: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report = check([clean])
    assert report.clean, report.inputs[0].findings
    assert main(["check", str(clean)]) == 0
    assert "clean" in capsys.readouterr().err


@pytest.mark.parametrize(
    "fault, demo",
    [("frozen", 0), ("rate_sag", 0), ("stamps_backwards", None), ("pairing", 0), ("idle_demo", 1), ("wrong_way", 0)],
)
def test_check_finds_each_injected_fault(corpus: dict[str, Path], fault: str, demo: int | None) -> None:
    (report,) = check([corpus[fault]]).inputs
    found = [f for f in report.findings if f.check == fault]
    assert found, report.findings
    assert found[0].demo == demo or demo is None
    # The corpus is a rewrite: it has the clean file's metadata and summary, so nothing else is blamed on them.
    assert not {f.check for f in report.findings} & {"incomplete", "no_metadata", "no_summary"}


def test_exit_codes_and_json(corpus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(corpus["frozen"]), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert not out["clean"] and out["findings"] >= 1 and out["thresholds"]["frozen_s"] == 0.5
    bad = tmp_path / "not.mcap"
    bad.write_text("not an mcap file")
    assert main(["check", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_fix_suggest_edits_make_the_faulty_recordings_clean(
    corpus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name in ("frozen", "pairing", "idle_demo", "wrong_way"):
        path = tmp_path / corpus[name].name
        shutil.copyfile(corpus[name], path)  # edits go beside the copy, not the shared corpus
        commands = fix_commands(check([path]))
        assert commands and all(c.startswith("demotape demos ") for c in commands), commands
        for command in commands:
            assert main(shlex.split(command)[1:]) == 0
        assert check([path]).clean, (name, commands)
    capsys.readouterr()


def test_a_fault_at_a_demos_start_is_trimmed_off(
    clean: Path, demos: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = rewrite(clean, tmp_path / "frozen-start.mcap", _frozen(demos, 0.0, 1.0))
    assert main(["check", str(path), "--fix-suggest"]) == 1
    (command,) = [line for line in capsys.readouterr().out.splitlines() if line.startswith("demotape demos")]
    assert command.startswith(f"demotape demos trim {path} 0 --start ")
    assert main(shlex.split(command)[1:]) == 0
    assert check([path]).clean


def test_a_crashed_session_is_reported(clean: Path, tmp_path: Path) -> None:
    data = clean.read_bytes()
    part = tmp_path / (clean.name + ".part")
    part.write_bytes(data[: len(data) * 2 // 3])
    (report,) = check([part]).inputs
    assert {"incomplete", "no_summary"} <= {f.check for f in report.findings}
    assert fix_commands(check([part])) == [f"demotape recover {part}"]


def test_shards_are_checked_too(clean: Path, corpus: dict[str, Path], tmp_path: Path) -> None:
    (good,) = slice_sessions(SliceConfig((clean,), tmp_path / "a", (5.0,), val_fraction=0), warn=lambda _: None)
    assert check([good.path]).clean
    (frozen,) = slice_sessions(
        SliceConfig((corpus["frozen"],), tmp_path / "b", (5.0,), val_fraction=0), warn=lambda _: None
    )
    assert "frozen" in {f.check for r in check([frozen.path]).inputs for f in r.findings}
    part = next(frozen.path.glob("*.parquet"))
    part.write_bytes(part.read_bytes()[:-10])
    assert {f.check for r in check([frozen.path]).inputs for f in r.findings} == {"shard_files"}


def test_thresholds_are_one_config() -> None:
    from demotape.recorder.config import CheckConfig

    with pytest.raises(RecorderError, match=r"CheckConfig\.frozen_s"):
        CheckConfig(frozen_s=0)
    assert dataclasses.asdict(CheckConfig())["max_gap_s"] == 0.2
    assert np.isclose(CheckConfig().min_rate_fraction, 0.8)


def _plain(demos: Any, grey: int | None) -> Fault:
    """Demo 0's frames from 1 to 2 s replaced by a plain grey view, a fresh JPEG of it each frame with one grey
    level of noise (a live camera over a plain table), or, with `grey` None, its first frame's bytes again."""
    rng = np.random.default_rng(0)
    held: dict[str, bytes] = {}

    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        if topic != topics.IMAGE.name or not _inside(t, demos, 0, 1.0, 2.0):
            return None
        image = np.clip(120 + rng.normal(0.0, 1.0, (64, 64, 3)), 0, 255).astype(np.uint8)
        jpeg = cv2.imencode(".jpg", image)[1].tobytes()
        data = jpeg if grey is not None else held.setdefault("jpeg", jpeg)
        return [(t, _image(msg, data=data))]

    return fault


def test_a_moving_view_of_a_plain_surface_is_not_frozen_unless_its_bytes_repeat(
    clean: Path, demos: Any, tmp_path: Path
) -> None:
    live = check([rewrite(clean, tmp_path / "plain.mcap", _plain(demos, 120))]).inputs[0]
    assert "frozen" not in {f.check for f in live.findings}  # thumbnails within 0.5 of each other, and flat
    stuck = check([rewrite(clean, tmp_path / "stuck.mcap", _plain(demos, None))]).inputs[0]
    (f,) = [f for f in stuck.findings if f.check == "frozen"]
    assert f.demo == 0 and f.start_s is not None and f.end_s is not None and f.end_s - f.start_s > 0.5
    textured = CheckConfig(frozen_flat_std=0)  # every view textured: near-equal thumbnails are unchanged
    assert "frozen" in {f.check for f in check([tmp_path / "plain.mcap"], textured).inputs[0].findings}
