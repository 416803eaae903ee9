"""tools/failure_modes.py sorts a study's failed trials by where they end (docs/results/varied/)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

TOOL = Path(__file__).parents[2] / "tools" / "failure_modes.py"


def _trial(success: bool, offset_m: float, tilt_deg: float) -> dict[str, object]:
    return {"success": success, "final_offset_m": offset_m, "final_tilt_deg": tilt_deg}


def test_aimed_near_misses_runaways_and_the_rest_are_counted(tmp_path: Path) -> None:
    aimed = math.degrees(math.atan2(0.06, 0.25))  # the cup's goal: 25 cm above the rim
    trials = [
        _trial(True, 0.01, 2.0),  # successes are not counted
        _trial(False, 0.06, aimed + 3.0),  # aimed at the rim from 6 cm beside the axis
        _trial(False, 0.04, math.degrees(math.atan2(0.04, 0.25))),
        _trial(False, 0.30, 20.0),  # far off
        _trial(False, 0.05, 44.0),  # tilted past 40 degrees
        _trial(False, 0.06, aimed + 9.0),  # near, but not aimed
    ]
    folder = tmp_path / "deploy" / "cup-16" / "seed-0" / "default"
    folder.mkdir(parents=True)
    (folder / "report.json").write_text(json.dumps({"task": {"name": "cup"}, "trials": trials}))
    out = subprocess.run([sys.executable, str(TOOL), str(tmp_path)], capture_output=True, text=True, check=True)
    assert "deploy/cup-16/seed-0/default: 5 of 6 failed; aimed 2, runaway 2, other 1" in out.stdout
    assert "all: 5 failed; aimed 2 (40%)" in out.stdout


def test_a_folder_without_reports_is_one_line(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, str(TOOL), str(tmp_path)], capture_output=True, text=True)
    assert done.returncode != 0 and f"no deploy reports under {tmp_path}/deploy/" in done.stderr
