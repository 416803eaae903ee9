"""Demo edits beside a session: slice, info, view and replay apply them; the recording's bytes never change;
undo restores; recover carries them; bad edits are one line and change nothing."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from demotape.cli import main
from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.player.replay import teacher_frames
from demotape.player.session import load_session
from demotape.recorder import RecorderError, RecordResult
from demotape.recorder.curate import edit_session, session_demos, undo_edit
from demotape.recorder.edits import load_edits, sidecar_path
from demotape.recorder.info import inspect_mcap
from demotape.recorder.recover import recover

PERIOD_S = 1 / 30


@pytest.fixture
def copy(session: RecordResult, tmp_path: Path) -> Path:
    """A private copy of the shared 40-second session (two demos), so edits do not leak between tests."""
    path = tmp_path / session.path.name
    shutil.copyfile(session.path, path)
    return path


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _slice(path: Path, out: Path) -> tuple[Shard, dict[str, object]]:
    (summary,) = slice_sessions(SliceConfig((path,), out, (5.0,), val_fraction=0, force=True), warn=lambda _: None)
    shard = Shard(summary.path)
    return shard, shard.manifest


def test_a_dropped_and_a_trimmed_demo_slice_to_exactly_the_kept_frames(copy: Path, tmp_path: Path) -> None:
    before = _sha(copy)
    demos = session_demos(copy)
    assert len(demos.starts) == 2
    whole, _ = _slice(copy, tmp_path / "whole")
    stamps = whole.table(["stamp_ns"]).column("stamp_ns").to_numpy()
    index = whole.table(["demo_index"]).column("demo_index").to_numpy()
    edit_session(copy, "drop", (0,))
    edit_session(copy, "trim", (1,), 1.0, 3.0)
    shard, manifest = _slice(copy, tmp_path / "edited")
    start = int(demos.starts[1])
    expected = stamps[(index == 1) & (stamps >= start + 1_000_000_000) & (stamps < start + 3_000_000_000)]
    got = shard.table(["stamp_ns"]).column("stamp_ns").to_numpy()
    assert np.array_equal(got, expected) and len(got) == 60
    assert manifest["recorded_seconds"] == pytest.approx(len(expected) * PERIOD_S, abs=1e-6)
    # The demo clock leaves out the dropped demo and the trimmed-off second: it runs 1 s + demo 0 shorter.
    clock = shard.table(["demo_clock_ns"]).column("demo_clock_ns").to_numpy()
    whole_clock = whole.table(["demo_clock_ns"]).column("demo_clock_ns").to_numpy()[stamps == got[0]]
    removed = int(demos.ends[0] - demos.starts[0]) + 1_000_000_000
    assert int(clock[0]) == int(whole_clock[0]) - removed
    entry = manifest["sources"][0]["edits"]  # type: ignore[index]
    assert entry["dropped"] == [0] and entry["trimmed"] == {"1": [1.0, 3.0]}
    assert [e["op"] for e in entry["log"]] == ["drop", "trim"]
    assert _sha(copy) == before  # the recording's bytes never change


def test_undo_restores_the_slice(copy: Path, tmp_path: Path) -> None:
    whole, _ = _slice(copy, tmp_path / "a")
    edit_session(copy, "drop", (1,))
    edit_session(copy, "trim", (0,), 0.5, 2.0)
    undo_edit(copy)
    undo_edit(copy)
    again, manifest = _slice(copy, tmp_path / "b")
    assert np.array_equal(whole.table(["stamp_ns"]).column("stamp_ns"), again.table(["stamp_ns"]).column("stamp_ns"))
    assert manifest["sources"][0]["edits"] is None  # type: ignore[index]  # an emptied log applies nothing
    with pytest.raises(RecorderError, match="no edits to undo"):
        undo_edit(copy)


def test_keep_restores_a_dropped_demo(copy: Path) -> None:
    edit_session(copy, "drop", (0, 1))
    edit_session(copy, "keep", (1,))
    assert load_edits(copy, session_demos(copy).session_id).state().dropped == {0}


def test_info_view_and_replay_apply_the_edits(copy: Path) -> None:
    info = inspect_mcap(copy)
    edit_session(copy, "drop", (0,))
    edit_session(copy, "trim", (1,), 1.0, 3.0)
    edited = inspect_mcap(copy)
    assert (edited["demos"], edited["demos_as_recorded"]) == (1, 2)
    assert edited["recorded_s"] == pytest.approx(2.0, abs=1e-6)
    assert edited["recorded_s_as_recorded"] == pytest.approx(info["recorded_s"])
    session = load_session(copy, joints=False)
    demo = session.demo_index()
    assert set(np.unique(demo)) == {-1, 1} and int(np.sum(demo == 1)) == 60
    frames, demos, _ = teacher_frames(session)
    assert len(frames) == 60 and set(demos) == {1}
    assert int(np.sum(session.demo_index(edited=False) == 0)) > 0


def test_edits_survive_recover(copy: Path, tmp_path: Path) -> None:
    edit_session(copy, "drop", (1,))
    report = recover(copy, tmp_path / "fixed.mcap")
    assert report.edits == sidecar_path(tmp_path / "fixed.mcap")
    assert load_edits(report.output, session_demos(copy).session_id).state().dropped == {1}
    # A crashed recording's sidecar is named for the final file: recover's default output keeps it.
    part = tmp_path / "crashed" / (copy.name + ".part")
    part.parent.mkdir()
    shutil.copyfile(copy, part)
    shutil.copyfile(sidecar_path(copy), sidecar_path(part))
    fixed = recover(part, part.with_name(copy.name))
    assert inspect_mcap(fixed.output)["demos"] == 1


def _one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    return err


def test_bad_edits_are_one_line_and_change_nothing(copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    edit_session(copy, "trim", (0,), 0.5, 2.0)
    sidecar = sidecar_path(copy)
    kept = sidecar.read_bytes()
    assert "no demo 7 (valid: 0-1)" in _one_line_error(["demos", "drop", str(copy), "7"], capsys)
    assert "already trimmed" in _one_line_error(["demos", "trim", str(copy), "0", "--start", "1"], capsys)
    assert "duration" in _one_line_error(["demos", "trim", str(copy), "1", "--end", "99"], capsys)
    assert "neither dropped nor trimmed" in _one_line_error(["demos", "keep", str(copy), "1"], capsys)
    assert sidecar.read_bytes() == kept
    other = json.loads(kept)
    other["session_id"] = "0" * 32
    sidecar.write_text(json.dumps(other))
    assert "holds the edits of session" in _one_line_error(["demos", "drop", str(copy), "1"], capsys)
    assert "holds the edits of session" in _one_line_error(["info", str(copy)], capsys)
    sidecar.write_text("{not json")
    assert "not valid JSON" in _one_line_error(["demos", "undo", str(copy)], capsys)
    assert "not valid JSON" in _one_line_error(["slice", str(copy), "--out", str(copy.parent / "s")], capsys)
    assert sidecar.read_text() == "{not json"
    assert not (copy.parent / "s").exists()


def test_demos_lists_every_demo_with_its_status(copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demos", "drop", str(copy), "1"]) == 0
    capsys.readouterr()
    assert main(["demos", str(copy), "--json"]) == 0
    (entry,) = json.loads(capsys.readouterr().out)["inputs"]
    assert [(d["demo"], d["status"]) for d in entry["demos"]] == [(0, "kept"), (1, "dropped")]
    assert entry["demos"][0]["frames"] > 0 and entry["demos"][0]["speed_mps"] > 0
