"""demotape's exports loaded by LeRobot 0.7.1 itself (`LeRobotDataset(repo_id, root=DIR)`, its default tolerance),
every frame read and its camera frame decoded. LeRobot does not install beside demotape (Python 3.12, its own
torch), so this runs `tools/lerobot_check.py` in LeRobot's own venv and skips, saying so, where there is none:

    ~/.pyenv/versions/3.12.1/bin/python -m venv /tmp/lerobot-venv
    /tmp/lerobot-venv/bin/pip install 'lerobot[dataset]==0.7.1'
    .venv/bin/python -m pytest -m lerobot -v     # DEMOTAPE_LEROBOT_PYTHON=... for another venv
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from demotape.dataset import ExportConfig, Shard, SliceConfig, export_lerobot, slice_sessions
from demotape.recorder import RecordResult

PYTHON = Path(os.environ.get("DEMOTAPE_LEROBOT_PYTHON", "/tmp/lerobot-venv/bin/python"))
CHECK = Path(__file__).resolve().parents[2] / "tools" / "lerobot_check.py"
pytestmark = [
    pytest.mark.lerobot,
    pytest.mark.skipif(not PYTHON.exists(), reason=f"no LeRobot venv at {PYTHON} (set DEMOTAPE_LEROBOT_PYTHON)"),
]


def _lerobot_reads(root: Path) -> dict:
    done = subprocess.run([str(PYTHON), str(CHECK), str(root)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("images", [False, True], ids=["video", "images"])
def test_lerobot_loads_an_export_of_a_study_shard_and_decodes_every_frame(
    session: RecordResult, tmp_path: Path, images: bool
) -> None:
    (summary,) = slice_sessions(SliceConfig((session.path,), tmp_path / "shards", (1.0,), fps=15.5))  # as the study
    report = export_lerobot(ExportConfig(summary.path, tmp_path / "lerobot", "lerobot", images=images))
    read = _lerobot_reads(tmp_path / "lerobot")
    shard = Shard(summary.path)
    demos = len(shard.manifest["split"]["train_demos"]) + len(shard.manifest["split"]["val_demos"])
    assert read["lerobot"] == "0.7.1"
    assert (
        (read["episodes"], read["frames"], read["fps"])
        == (demos, report.frames, report.fps)
        == (demos, report.frames, 15)
    )
    assert len(read["image_means"]) == read["frames"] and read["image_shapes"] == [[3, 224, 224]]
    assert 0.0 <= read["pixel_range"][0] < read["pixel_range"][1] <= 1.0
    record = json.loads((tmp_path / "lerobot" / "meta/demotape.json").read_text())
    table = shard.table()
    row = {s: i for i, s in enumerate(table.column("stamp_ns").to_pylist())}
    rows = [row[s] for e in record["episodes"] for s in e["stamp_ns"]]
    twists = np.stack([table.column(c).to_numpy() for c in ("vx", "vy", "vz", "wx", "wy", "wz")], axis=1)[rows]
    assert np.abs(np.array(read["actions"]) - twists).max() <= 1e-6
    assert read["lengths"] == [e["frames"] for e in record["episodes"]]
    assert set(read["tasks"]) == {"cup"}
