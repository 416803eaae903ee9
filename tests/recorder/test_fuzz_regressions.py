"""What the MCAP fuzzer (tools/fuzz_mcap.py) found, minimized, and that its core keeps running clean.

Each finding is kept twice: the fuzzer's minimized reproducer under tests/data/fuzz/ (every ingest entry point
must read it or raise demotape's own error), and the smallest input built by hand that shows the bug, with the
behaviour it must have now.
"""

from __future__ import annotations

import contextlib
import importlib.util
import struct
import sys
from pathlib import Path
from types import ModuleType

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from demotape.dataset import DatasetError
from demotape.dataset._inputs import read_input
from demotape.player import PlayerError
from demotape.player.session import load_session
from demotape.recorder import McapStream, RecorderError, ros2
from demotape.recorder._scan import ScanState, scan
from demotape.recorder.info import inspect_mcap
from demotape.recorder.recover import recover
from demotape.robot import Twist

ROOT = Path(__file__).resolve().parents[2]
FUZZ = ROOT / "tests" / "data" / "fuzz"
IMAGE, TWIST = "sensor_msgs/msg/CompressedImage", "geometry_msgs/msg/TwistStamped"
JPEG = b"\xff\xd8\xff\xe0" + b"\x00" * 16 + b"\xff\xd9"  # SOI ... EOI: whole enough for the slicer's check
LATE = 2**64 - 1  # a valid MCAP log time (uint64) that no int64 nanosecond stamp can hold


def _mcap(path: Path, messages: list[tuple[str, str, int, bytes]]) -> Path:
    """A tiny unchunked ROS 2 MCAP of (topic, msgtype, log time, payload)."""
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start("ros2", "fuzz regression")
        ids: dict[str, int] = {}
        for topic, msgtype, t, data in messages:
            if topic not in ids:
                ids[topic] = w.register_channel(topic, "cdr", w.register_schema(msgtype, "ros2msg", b""))
            w.add_message(ids[topic], t, data, t)
        w.finish()
    return path


def _image(t: int, stamp: int | None = None) -> tuple[str, str, int, bytes]:
    return ("/camera/image/compressed", IMAGE, t, ros2.compressed_image(t if stamp is None else stamp, "cam", JPEG))


def _twist(t: int, stamp: int | None = None) -> tuple[str, str, int, bytes]:
    return ("/teleop/twist", TWIST, t, ros2.twist_stamped(t if stamp is None else stamp, "tool0", Twist(0.1)))


@pytest.mark.parametrize("name", sorted(p.name for p in FUZZ.glob("*.mcap")))
def test_fuzz_reproducer_reads_or_raises_our_error(name: str, tmp_path: Path) -> None:
    path = FUZZ / name
    before = path.read_bytes()
    list(scan(path, ScanState()))  # the scanner itself never raises
    calls = [
        (lambda: list(McapStream(path)), RecorderError),
        (lambda: inspect_mcap(path), RecorderError),
        (lambda: recover(path, tmp_path / "out.mcap"), RecorderError),
        (lambda: read_input(path), DatasetError),
    ]
    for call, ours in calls:
        with contextlib.suppress(ours):
            call()
    assert path.read_bytes() == before


def test_repeated_header_does_not_restart_the_recovered_file(tmp_path: Path) -> None:
    data = _mcap(tmp_path / "one.mcap", [_twist(1_000)]).read_bytes()
    end = 8 + 9 + struct.unpack_from("<Q", data, 9)[0]  # magic, then the header record
    doubled = tmp_path / "doubled.mcap"
    doubled.write_bytes(data[:end] + data[8:end] + data[end:])
    report = recover(doubled, tmp_path / "fixed.mcap")
    assert report.messages == 1
    state = ScanState()
    assert sum(1 for r in scan(report.output, state) if type(r).__name__ == "Header") == 1 and state.complete
    with open(report.output, "rb") as f:
        assert [m.log_time for _, _, m in make_reader(f).iter_messages()] == [1_000]


def test_info_reports_a_log_time_past_int64(tmp_path: Path) -> None:
    info = inspect_mcap(_mcap(tmp_path / "late.mcap", [_twist(5), _twist(LATE, stamp=0)]))
    assert info["topics"]["/teleop/twist"]["last_ns"] == LATE and info["end_ns"] == LATE
    assert info["message_count"] == 2


def test_slice_input_skips_log_times_past_int64_with_a_warning(tmp_path: Path) -> None:
    # Stamp 0 in the header: the stamp falls back to the log time, as for headerless types.
    path = _mcap(tmp_path / "late.mcap", [_image(10), _twist(10), _image(LATE, stamp=0), _twist(20)])
    data = read_input(path)
    assert list(data.image_stamps) == [10] and list(data.twist_stamps) == [10, 20]
    assert any("beyond 2^63 - 1 ns" in w for w in data.warnings)


def test_player_skips_log_times_past_int64(tmp_path: Path) -> None:
    path = _mcap(tmp_path / "late.mcap", [_image(10), _image(LATE, stamp=0), _twist(10)])
    assert list(load_session(path).image_stamps) == [10]


def test_corrupt_cdr_message_is_a_dropped_frame_or_a_skipped_twist(tmp_path: Path) -> None:
    image, twist = _image(30), _twist(30)
    path = _mcap(
        tmp_path / "cut.mcap",
        [_image(10), _twist(10), (*image[:3], image[3][:9]), (*twist[:3], twist[3][:9])],
    )
    data = read_input(path)
    assert len(data.images) == 2 and data.images[1] is None and list(data.twist_stamps) == [10]
    assert any("not valid geometry_msgs/msg/TwistStamped" in w for w in data.warnings)
    with pytest.raises(PlayerError, match="corrupt sensor_msgs/msg/CompressedImage message"):
        load_session(path)


def _fuzzer() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fuzz_mcap", ROOT / "tools" / "fuzz_mcap.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the file executes
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fuzz_seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    seeds: dict[str, bytes] = _fuzzer().build_seeds(tmp_path_factory.mktemp("fuzz-seeds"))
    return seeds


def test_fuzzer_core_runs_a_few_hundred_clean_iterations(fuzz_seeds: dict[str, bytes]) -> None:
    fuzz = _fuzzer()
    assert all(len(fuzz.record_offsets(data)) > 5 for data in fuzz_seeds.values())
    stats = fuzz.fuzz(fuzz_seeds, iterations=300, seed=0, minimize_s=2.0, say=lambda line: None)
    assert stats.iterations >= 300
    assert not stats.findings, [f"{' | '.join(f.signature)}: {f.message}" for f in stats.findings]


def test_fuzzer_reports_a_planted_bug_once_and_minimized(
    fuzz_seeds: dict[str, bytes], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    fuzz = _fuzzer()

    def planted(path: Path) -> dict[str, object]:
        info = inspect_mcap(path)
        if not info["complete"]:
            raise ValueError("planted: incomplete file")
        return info

    monkeypatch.setattr(fuzz, "inspect_mcap", planted)
    stats = fuzz.fuzz(fuzz_seeds, iterations=60, seed=0, minimize_s=2.0, out=tmp_path, say=lambda line: None)
    assert [f.signature[:2] for f in stats.findings] == [("info", "ValueError")]
    (saved,) = tmp_path.glob("001-info-ValueError.mcap")
    assert saved.read_bytes() == stats.findings[0].data
    assert len(saved.read_bytes()) < min(len(d) for d in fuzz_seeds.values())
