"""`view`: an .rrd that rerun verifies, with the blueprint's entities and one row per message."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from demotape.player import PlayerError, load_session, view
from demotape.recorder import RecordResult
from demotape.recorder.info import inspect_mcap


def _rows(path: Path) -> Counter[str]:
    rows: Counter[str] = Counter()
    for chunk in RrdReader(path).store().stream().to_chunks():
        rows[chunk.entity_path] += chunk.num_rows
    return rows


def test_view_saves_a_verified_rrd_with_every_message(session: RecordResult, tmp_path: Path) -> None:
    out = view(session.path, save=tmp_path / "s.rrd")
    assert out == tmp_path / "s.rrd" and not (tmp_path / "s.rrd.part").exists()
    verify = subprocess.run(
        [Path(sys.executable).parent / "rerun", "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120
    )
    assert verify.returncode == 0, verify.stderr
    rows = _rows(out)
    info = inspect_mcap(session.path)["topics"]
    n = session.frames
    assert rows["/camera/image"] == n
    for source in ("teleop", "safety", "applied"):
        for group in ("linear", "angular"):
            assert rows[f"/twist/{group}/{source}"] == n + 1  # + the static series names and colours
    assert rows["/world/ee"] == n
    assert rows["/world/cup"] == info["/world/cup_pose"]["count"]
    assert rows["/recording"] == info["/teleop/recording"]["count"] + 1
    assert rows["/events"] == 2 * session.demos or rows["/events"] == 2 * session.demos - 1
    for static in (
        "/world/ee_trajectory",
        "/world/workspace/spheres",
        "/world/workspace/cylinders",
        "/world/workspace/planes",
        "/world/cup/body",
    ):
        assert rows[static] == 1, static
    assert "/twist/linear/policy" not in rows
    blueprints = RrdReader(out).blueprints()
    assert len(blueprints) == 1


def test_view_with_a_policy_adds_its_twist_per_frame(session: RecordResult, policy_path: Path, tmp_path: Path) -> None:
    rows = _rows(view(session.path, policy_path=policy_path, save=tmp_path / "p.rrd"))  # type: ignore[arg-type]
    assert rows["/twist/linear/policy"] == rows["/twist/angular/policy"] == session.frames + 1


def test_view_refuses_to_overwrite_and_reports_bad_inputs(session: RecordResult, tmp_path: Path) -> None:
    (tmp_path / "s.rrd").write_bytes(b"keep")
    with pytest.raises(PlayerError, match="exists"):
        view(session.path, save=tmp_path / "s.rrd")
    assert (tmp_path / "s.rrd").read_bytes() == b"keep"
    with pytest.raises(PlayerError, match="no such checkpoint"):
        view(session.path, policy_path=tmp_path / "none.pt", save=tmp_path / "t.rrd")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"garbage")
    with pytest.raises(PlayerError, match="not an MCAP"):
        load_session(bad)
