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


@pytest.fixture(scope="module")
def sensors(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A two-camera shard with the wrench and the gripper (tests/dataset/_sensor_shard.py)."""
    from tests._sensors import record_sensor_session
    from tests.dataset._sensor_shard import sensor_shard

    session = record_sensor_session(tmp_path_factory.mktemp("sensor-session"), seconds=20.0)
    return sensor_shard(session, tmp_path_factory.mktemp("sensor-shard"))


def _thumb(rgb: np.ndarray) -> np.ndarray:
    """A frame (H x W x 3 uint8 RGB) as LeRobot's check reports it: in [0, 1], 8 x 8 block means, (3, pixels)."""
    h, w = rgb.shape[0] // 8, rgb.shape[1] // 8
    return (rgb / 255.0).reshape(h, 8, w, 8, 3).mean(axis=(1, 3)).reshape(-1, 3).T


def _jpeg_thumb(jpeg: bytes) -> np.ndarray:
    import cv2

    return _thumb(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)[..., ::-1])


def _video_thumbs(path: Path) -> np.ndarray:
    """Every frame of an mp4, decoded in order (PyAV), as `_thumb`s."""
    import av

    with av.open(str(path)) as container:
        return np.stack([_thumb(f.to_ndarray(format="rgb24")) for f in container.decode(video=0)])


def _is_its_rows_frame(thumbs: list, jpegs: list[bytes]) -> float:
    """The share of frames LeRobot decoded whose nearest recorded frame, of those 6 rows either side, is
    their own row's (a frame decoded at the wrong time is nearer another)."""
    hits = []
    for k in range(6, len(jpegs) - 6):
        window = jpegs[k - 6 : k + 7]
        off = [np.abs(np.array(thumbs[k]) - _jpeg_thumb(j)).mean() for j in window]
        hits.append(window[int(np.argmin(off))] == jpegs[k])
    return float(np.mean(hits))


@pytest.mark.parametrize("images", [False, True], ids=["video", "images"])
def test_lerobot_loads_a_two_camera_export_with_the_wrench_in_its_state(
    sensors: Path, tmp_path: Path, images: bool
) -> None:
    from tests.dataset._sensor_shard import WRENCH_COLUMNS

    report = export_lerobot(ExportConfig(sensors, tmp_path / "lerobot", "lerobot", images=images))
    read = _lerobot_reads(tmp_path / "lerobot")
    assert read["lerobot"] == "0.7.1" and (read["frames"], read["fps"]) == (report.frames, 30)
    wrench = ["fx", "fy", "fz", "tx", "ty", "tz"]
    assert read["state_names"] == ["x", "y", "z", "qx", "qy", "qz", "qw", *wrench, "gripper_opening"]
    assert read["action_names"] == ["vx", "vy", "vz", "wx", "wy", "wz", "gripper"]
    cameras = read["cameras"]
    assert sorted(cameras) == ["observation.images.scene", "observation.images.wrist"]
    assert {k: c["decoded"] for k, c in cameras.items()} == dict.fromkeys(cameras, report.frames)  # every frame
    assert cameras["observation.images.wrist"]["shapes"] == [[3, 64, 64]]
    assert cameras["observation.images.scene"]["shapes"] == [[3, 72, 96]]
    assert all(0.0 <= c["pixel_range"][0] < c["pixel_range"][1] <= 1.0 for c in cameras.values())
    table = Shard(sensors).table()
    record = json.loads((tmp_path / "lerobot" / "meta/demotape.json").read_text())
    row = {s: i for i, s in enumerate(table.column("stamp_ns").to_pylist())}
    rows = [row[s] for e in record["episodes"] for s in e["stamp_ns"]]
    pose = [f"pose_{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw")]
    state = np.stack([table.column(c).to_numpy() for c in (*pose, *WRENCH_COLUMNS, "gripper_opening")], axis=1)
    action = np.stack([table.column(c).to_numpy() for c in ("vx", "vy", "vz", "wx", "wy", "wz", "gripper")], axis=1)
    assert np.abs(np.array(read["states"]) - state[rows]).max() <= 1e-6
    assert np.abs(np.array(read["actions"]) - action[rows]).max() <= 1e-6
    for key, column in (("observation.images.wrist", "image"), ("observation.images.scene", "image_scene")):
        jpegs = [table.column(column)[r].as_py() for r in rows]
        thumbs = np.array(cameras[key]["thumbs"])
        assert np.abs(thumbs - np.stack([_jpeg_thumb(j) for j in jpegs])).max() < (0.02 if images else 0.2)
        if images:  # the recorded JPEGs: each frame LeRobot read is its row's own
            assert _is_its_rows_frame(cameras[key]["thumbs"], jpegs) > 0.9
        else:  # frame k at timestamp k / fps is the mp4's k-th frame (which test_lerobot_sensors ties to row k)
            mp4 = tmp_path / "lerobot" / f"videos/{key}/chunk-000/file-000.mp4"
            assert np.abs(thumbs - _video_thumbs(mp4)).max() < 1e-3
