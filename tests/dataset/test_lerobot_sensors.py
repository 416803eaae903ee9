"""The LeRobot export and import of a shard with sensors (#44): every camera its own feature and video, the wrench
and the gripper opening in `observation.state` with their names, the gripper command as the action's 7th
component; and `slice` of the export gives the same rows back.

The shard is a `tests/_sensors.py` session (the `scene` camera at 15 Hz beside the 30 Hz wrist camera, a 125 Hz
wrench, a gripper) sliced by today's slicer, its sensor columns added by `_sensor_shard` until the slicer writes
them itself."""

from __future__ import annotations

import json
from pathlib import Path

import av
import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from demotape.dataset import DatasetError, ExportConfig, Shard, SliceConfig, export_lerobot, slice_sessions
from tests._sensors import record_sensor_session
from tests.dataset._sensor_shard import WRENCH_COLUMNS, rewrite, sensor_shard

POSE = ("x", "y", "z", "qx", "qy", "qz", "qw")
TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")
WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")
WRIST, SCENE = "observation.images.wrist", "observation.images.scene"
STATE_COLUMNS = (*(f"pose_{c}" for c in POSE), *WRENCH_COLUMNS, "gripper_opening")
ACTION_COLUMNS = (*TWIST, "gripper")
DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"


@pytest.fixture(scope="module")
def sensor_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20 s session of the scripted teacher with every sensor (one demo of about 150 frames)."""
    return record_sensor_session(tmp_path_factory.mktemp("sensor-session"), seconds=20.0)


@pytest.fixture(scope="module")
def sensors(sensor_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return sensor_shard(sensor_path, tmp_path_factory.mktemp("sensor-shard"))


@pytest.fixture(scope="module")
def trips(sensors: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Shard]]:
    """mode -> (the export, the export sliced back), as video and as images."""
    out = tmp_path_factory.mktemp("sensor-trips")
    made = {}
    for name, images in (("video", False), ("images", True)):
        export_lerobot(ExportConfig(sensors, out / name, "lerobot", images=images))
        (back,) = slice_sessions(SliceConfig((out / name,), out / f"{name}-back", (1000.0,)), warn=lambda _: None)
        made[name] = (out / name, Shard(back.path, verify=True))
    return made


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


def _rows(shard: Shard, root: Path) -> np.ndarray:
    """The shard row of every exported frame, in frame order."""
    row = {s: i for i, s in enumerate(shard.table(["stamp_ns"]).column("stamp_ns").to_pylist())}
    return np.array([row[s] for e in _json(root / "meta/demotape.json")["episodes"] for s in e["stamp_ns"]])


def _columns(shard: Shard, names: tuple[str, ...]) -> np.ndarray:
    table = shard.table(list(names))
    return np.stack([table.column(c).to_numpy() for c in names], axis=1)


def _bgr(jpeg: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).astype(np.float64)


@pytest.mark.parametrize("name", ["video", "images"])
def test_each_camera_is_a_feature_and_the_wrench_and_gripper_are_named_in_state_and_action(
    trips: dict[str, tuple[Path, Shard]], name: str
) -> None:
    root, _ = trips[name]
    feats = _json(root / "meta/info.json")["features"]
    assert list(feats)[:4] == [WRIST, SCENE, "observation.state", "action"]
    assert feats[WRIST]["shape"] == [64, 64, 3] and feats[SCENE]["shape"] == [72, 96, 3]
    assert {feats[k]["dtype"] for k in (WRIST, SCENE)} == {"video" if name == "video" else "image"}
    state, action = feats["observation.state"], feats["action"]
    assert (state["dtype"], state["shape"]) == ("float32", [14])
    assert state["names"] == [*POSE, *WRENCH, "gripper_opening"]
    assert (action["dtype"], action["shape"], action["names"]) == ("float32", [7], [*TWIST, "gripper"])
    stats = _json(root / "meta/stats.json")
    assert np.asarray(stats[SCENE]["mean"]).shape == (3, 1, 1) and stats[SCENE]["mean"] != stats[WRIST]["mean"]
    assert len(stats["observation.state"]["mean"]) == 14 and len(stats["action"]["mean"]) == 7
    columns = pq.read_schema(root / EPISODES).names
    assert all((f"stats/{k}/mean" in columns) for k in (WRIST, SCENE))
    videos = {f"videos/{k}/{c}" for k in (WRIST, SCENE) for c in ("chunk_index", "from_timestamp")}
    assert videos <= set(columns) if name == "video" else not any(c.startswith("videos/") for c in columns)


@pytest.mark.parametrize("name", ["video", "images"])
def test_state_and_action_are_the_rows_pose_wrench_opening_twist_and_gripper(
    sensors: Path, trips: dict[str, tuple[Path, Shard]], name: str
) -> None:
    root, _ = trips[name]
    shard = Shard(sensors)
    rows = _rows(shard, root)
    assert len(rows) == shard.manifest["frames"]  # a 30 Hz shard: every row on the grid
    data = pq.read_table(root / DATA)
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False))
    action = np.stack(data.column("action").to_numpy(zero_copy_only=False))
    assert np.array_equal(state, _columns(shard, STATE_COLUMNS)[rows])
    assert np.array_equal(action, _columns(shard, ACTION_COLUMNS)[rows])
    assert np.ptp(state[:, 7:13], axis=0)[[0, 1, 2, 3]].min() > 0.01  # the wrench moves: a real column, not zeros
    assert 0.01 < state[:, 13].min() < state[:, 13].max() < 0.07  # the opening, 0.04 +- 0.03 m


def test_each_camera_video_holds_the_frame_in_force_at_each_row(
    sensors: Path, trips: dict[str, tuple[Path, Shard]]
) -> None:
    root, _ = trips["video"]
    shard = Shard(sensors)
    rows = _rows(shard, root)
    fps = _json(root / "meta/info.json")["fps"]
    scene = shard.table(["image_scene"]).column("image_scene").to_pylist()
    with av.open(str(root / f"videos/{SCENE}/chunk-000/file-000.mp4")) as container:
        decoded = [(float(f.pts * f.time_base), f.to_ndarray(format="bgr24")) for f in container.decode(video=0)]
    assert np.allclose([t for t, _ in decoded], np.arange(len(rows)) / fps, atol=1e-6)
    own = [np.abs(decoded[k][1] - _bgr(scene[rows[k]])).mean() for k in range(len(rows))]
    assert max(own) < 6  # within JPEG and video loss
    # and it is the row's own frame: of the scene frames 6 rows either side (the arm moving), the nearest to
    # the decoded frame is the row's (the video's loss is the larger difference, hence the majority)
    nearest = []
    for k in range(6, len(rows) - 6):
        window = [scene[rows[k + d]] for d in range(-6, 7)]
        off = [np.abs(decoded[k][1] - _bgr(j)).mean() for j in window]
        nearest.append(window[int(np.argmin(off))] == scene[rows[k]])
    assert np.mean(nearest) > 0.9


def test_images_mode_stores_each_camera_s_recorded_jpeg_bytes(
    sensors: Path, trips: dict[str, tuple[Path, Shard]]
) -> None:
    root, _ = trips["images"]
    shard = Shard(sensors)
    rows = _rows(shard, root)
    data = pq.read_table(root / DATA)
    for key, column in ((WRIST, "image"), (SCENE, "image_scene")):
        stored = data.column(key).combine_chunks().field("bytes").to_pylist()
        recorded = shard.table([column]).column(column).to_pylist()
        assert stored == [recorded[r] for r in rows]
    assert not (root / "videos").exists()


def test_demotape_json_records_the_sensors_and_each_camera_frame_s_capture_time(
    sensors: Path, trips: dict[str, tuple[Path, Shard]]
) -> None:
    root, _ = trips["video"]
    shard = Shard(sensors)
    record = _json(root / "meta/demotape.json")
    manifest = shard.manifest["sensors"]
    assert [c["key"] for c in record["sensors"]["cameras"]] == [SCENE]
    assert {k: v for k, v in record["sensors"]["cameras"][0].items() if k != "key"} == manifest["cameras"][0]
    assert record["sensors"]["wrench"] == manifest["wrench"] and record["sensors"]["gripper"] == manifest["gripper"]
    assert (
        record["state"]["names"] == [*POSE, *WRENCH, "gripper_opening"] and record["state"]["wrench_frame"] == "tool0"
    )
    assert record["action"]["names"] == [*TWIST, "gripper"]
    stamps = shard.table(["image_scene_stamp_ns"]).column("image_scene_stamp_ns").to_numpy()
    captured = [s for e in record["episodes"] for s in e["camera_stamp_ns"]["scene"]]
    assert captured == stamps[_rows(shard, root)].tolist()


@pytest.mark.parametrize("name", ["video", "images"])
def test_export_then_slice_gives_every_column_back(
    sensors: Path, trips: dict[str, tuple[Path, Shard]], name: str
) -> None:
    root, back = trips[name]
    original = Shard(sensors)
    rows = _rows(original, root)
    assert back.manifest["frames"] == len(rows) == original.manifest["frames"]
    values = ("demo_index", *TWIST, *(f"pose_{c}" for c in POSE), *WRENCH_COLUMNS, "gripper", "gripper_opening")
    assert np.array_equal(_columns(back, values), _columns(original, values)[rows])  # bit for bit
    ages = ("stamp_ns", "image_scene_stamp_ns")
    old_age, new_age = (np.diff(_columns(s, ages), axis=1)[:, 0] for s in (original, back))
    # each scene frame as old at its row as it was recorded, to the import clock's rounding (float32 timestamps)
    assert np.abs(new_age - old_age[rows]).max() < 1000 and np.ptp(old_age) > 30e6
    assert back.table_columns() == original.table_columns()
    for column in ("image", "image_scene"):
        old = original.table([column]).column(column).to_pylist()
        new = back.table([column]).column(column).to_pylist()
        if name == "images":
            assert new == [old[r] for r in rows]  # the JPEG bytes, untouched both ways
        else:
            assert max(np.abs(_bgr(new[k]) - _bgr(old[r])).mean() for k, r in enumerate(rows)) < 6
    sensors_back = back.manifest["sensors"]
    assert sensors_back["cameras"] == original.manifest["sensors"]["cameras"]
    assert sensors_back["gripper"] == original.manifest["sensors"]["gripper"]
    assert sensors_back["wrench"]["columns"] == original.manifest["sensors"]["wrench"]["columns"]
    assert sensors_back["wrench"]["frame"] == "tool0"


def test_a_lerobot_dataset_without_demotape_s_record_still_gives_each_camera_and_the_wrench(
    trips: dict[str, tuple[Path, Shard]], tmp_path: Path
) -> None:
    import shutil

    root = tmp_path / "theirs"
    shutil.copytree(trips["images"][0], root)
    (root / "meta/demotape.json").unlink()  # as another writer would leave it: LeRobot's files alone
    (summary,) = slice_sessions(SliceConfig((root,), tmp_path / "out", (1000.0,)), warn=lambda _: None)
    back = Shard(summary.path, verify=True)
    _, ours = trips["images"]
    assert back.table_columns() == ours.table_columns()
    names = (*WRENCH_COLUMNS, "gripper", "gripper_opening", "image_scene")
    assert back.table(list(names)).to_pydict() == ours.table(list(names)).to_pydict()
    stamps = _columns(back, ("stamp_ns", "image_scene_stamp_ns"))
    assert np.array_equal(stamps[:, 0], stamps[:, 1])  # no record of the frames' age: each at its row
    camera = back.manifest["sensors"]["cameras"][0]
    assert (camera["name"], camera["width"], camera["height"], camera["rate_hz"]) == ("scene", 96, 72, None)


def test_a_row_without_a_wrench_value_is_refused_and_nothing_is_written(sensors: Path, tmp_path: Path) -> None:
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(sensors, bad)
    table = Shard(bad).table()
    wrench = table.column("wrench_fz").to_numpy().copy()
    wrench[5] = np.nan
    rewrite(bad, table.set_column(table.schema.get_field_index("wrench_fz"), "wrench_fz", [wrench]))
    with pytest.raises(DatasetError) as err:
        export_lerobot(ExportConfig(bad, tmp_path / "out", "lerobot"))
    assert "wrench_fz has no value in 1 rows; LeRobot has no missing values" in str(err.value)
    assert "\n" not in str(err.value) and sorted(p.name for p in tmp_path.iterdir()) == ["bad"]


def test_lerobot_image_picks_the_camera_of_image_and_the_wrist_becomes_a_named_column(
    trips: dict[str, tuple[Path, Shard]], tmp_path: Path
) -> None:
    root, ours = trips["images"]
    config = SliceConfig((root,), tmp_path, (1000.0,), lerobot_image=SCENE)
    (summary,) = slice_sessions(config, warn=lambda _: None)
    swapped = Shard(summary.path, verify=True)
    assert swapped.table(["image"]).column("image").to_pylist() == ours.table(["image_scene"]).column(0).to_pylist()
    assert swapped.table(["image_wrist"]).column(0).to_pylist() == ours.table(["image"]).column(0).to_pylist()
    assert [c["name"] for c in swapped.manifest["sensors"]["cameras"]] == ["wrist"]


def test_inputs_with_other_sensors_are_refused_together(trips: dict[str, tuple[Path, Shard]], tmp_path: Path) -> None:
    from tests._lerobot import VIDEO

    with pytest.raises(DatasetError) as err:
        slice_sessions(SliceConfig((trips["images"][0], VIDEO), tmp_path / "out", (1000.0,)), warn=lambda _: None)
    # The sensor session's task lists its camera, so the two inputs are of different tasks: refused for that
    # first (inputs of one task with different sensors: tests/dataset/test_slice_sensors.py)
    assert "cannot slice inputs of different tasks" in str(err.value)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "out").exists()


def test_an_old_camera_frame_at_an_episode_s_start_stays_in_its_episode() -> None:
    from demotape.dataset.lerobot._import_sensors import SensorFrames, read_sensors
    from demotape.dataset.lerobot._sensors import find_parts

    period = 33_333_333
    stamps = np.array([0, period, 2 * period, 5 * period, 6 * period], np.int64)  # two episodes, 2 periods apart
    frames = SensorFrames(
        stamps, np.array([0, 0, 0, 1, 1]), None, np.zeros((5, 6)), {SCENE: [b"a", b"a", b"b", b"c", b"c"]}
    )
    ages = [0, period, 0, 3 * period, 4 * period]  # a 5 Hz camera: the new episode's first frame 100 ms old
    record = {"episodes": [{"stamp_ns": [10, 20, 30], "camera_stamp_ns": {"scene": [10, 20 - ages[1], 30]}}]}
    record["episodes"].append({"stamp_ns": [40, 50], "camera_stamp_ns": {"scene": [40 - ages[3], 50 - ages[4]]}})
    sensors = read_sensors(find_parts(None, None), frames, record)
    assert sensors is not None and list(sensors.cameras) == ["scene"]
    camera = sensors.cameras["scene"].stamps
    assert camera[:3].tolist() == [0, 0, 2 * period]  # the recorded ages, in the first episode
    assert camera[3] == camera[4] == 2 * period + 1  # not before the first episode's last frame
    assert np.all(np.diff(camera) >= 0)
