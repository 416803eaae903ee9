"""`slice` of sessions with sensors beyond the wrist camera: each sensor's column resampled to the wrist frames
(the latest sample at or before each), checked value for value against an independent reading of the file and
against the fixture's known signals; bad sensor sessions refused; shards of plain sessions unchanged."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from demotape.dataset import DatasetError, Shard, SliceConfig, _write, slice_sessions
from demotape.dataset._write import SCHEMA, TableRows, write_shard
from tests._mcap import read_topics
from tests._sensors import SCENE_CAMERA, opening_at, wrench_at

from ._foreign import SCENE_IMAGE, WRENCH, Message, between, rewrite, sensor_session

SENSOR_COLUMNS = [
    "image_scene",
    "image_scene_stamp_ns",
    *(f"wrench_{a}" for a in ("fx", "fy", "fz", "tx", "ty", "tz")),
    "gripper",
    "gripper_opening",
]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return sensor_session(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="module")
def sliced(recorded: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Shard]:
    tmp = tmp_path_factory.mktemp("sliced")
    path = rewrite(recorded, tmp / "foreign.mcap")
    slice_sessions(SliceConfig((path,), tmp / "shards", (10.0,)), warn=lambda line: None)
    return path, Shard(tmp / "shards" / "cup-10", verify=True)


def _latest(stamps: list[int], t: int) -> int:
    return int(np.searchsorted(np.asarray(stamps), t, side="right")) - 1


def _stamp(msg: object) -> int:
    s = msg.header.stamp  # type: ignore[attr-defined]
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def test_sensor_columns_follow_todays_and_hold_the_latest_sample_at_each_wrist_frame(
    sliced: tuple[Path, Shard],
) -> None:
    path, shard = sliced
    table = shard.table()
    assert table.column_names == [*SCHEMA.names, *SENSOR_COLUMNS] and table.num_rows > 100
    read = read_topics(path)  # mcap + mcap_ros2: not demotape's reader
    wrench = [(_stamp(m), m.wrench) for _, m in read[WRENCH]]
    scene = [(_stamp(m), bytes(m.data)) for _, m in read[SCENE_IMAGE]]
    command = [(t, m.data) for t, m in read["/gripper/command"]]
    start = wrench[0][0]  # the sensor's first sample is at the session's start
    for row in table.to_pylist():
        t = row["stamp_ns"]
        k = _latest([s for s, _ in wrench], t)
        w = wrench[k][1]
        got = [row[f"wrench_{a}"] for a in ("fx", "fy", "fz", "tx", "ty", "tz")]
        assert got == [np.float32(v) for v in (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)]
        assert got == pytest.approx(wrench_at((wrench[k][0] - start) / 1e9), abs=1e-5)
        assert 0 <= t - wrench[k][0] < 1e9 / 125
        j = _latest([s for s, _ in scene], t)
        assert row["image_scene"] == scene[j][1] and row["image_scene_stamp_ns"] == scene[j][0]
        assert 0 <= t - scene[j][0] < 1e9 / SCENE_CAMERA.rate_hz
        assert row["gripper"] == np.float32(command[_latest([s for s, _ in command], t)][1])
        assert row["gripper_opening"] == pytest.approx(opening_at((t - start) / 1e9), abs=1e-6)


def test_the_manifest_lists_the_sensors_with_the_wrench_stats_of_the_train_rows(sliced: tuple[Path, Shard]) -> None:
    _, shard = sliced
    sensors = shard.manifest["sensors"]
    (camera,) = sensors["cameras"]
    assert camera == {
        "name": "scene",
        "column": "image_scene",
        "stamp_column": "image_scene_stamp_ns",
        "width": 96,
        "height": 72,
        "fovy_deg": 60.0,
        "rate_hz": 15.0,
        "mount": "world",
        "position": [1.1, 0.0, 0.6],
        "look_at": [0.45, 0.0, 0.05],
        "optical_quat_xyzw": pytest.approx(list(SCENE_CAMERA.optical_quat_xyzw())),
    }
    columns = [f"wrench_{a}" for a in ("fx", "fy", "fz", "tx", "ty", "tz")]
    table = shard.table(["split", *columns])
    train = np.array(table.column("split").to_pylist()) == "train"
    values = np.stack([table.column(c).to_numpy() for c in columns], axis=1).astype(np.float64)[train]
    wrench = sensors["wrench"]
    assert {k: wrench[k] for k in ("columns", "frame", "units")} == {
        "columns": columns,
        "frame": "tool0",
        "units": "N, N m",
    }
    assert wrench["mean"] == pytest.approx(values.mean(axis=0).tolist())
    assert wrench["std"] == pytest.approx(np.maximum(values.std(axis=0), 1e-6).tolist())
    assert sensors["gripper"] == {"columns": ["gripper", "gripper_opening"]}
    assert len(shard.manifest["twist"]["mean"]) == 6  # the twist entry is today's


def _refused(recorded: Path, tmp_path: Path, fault: Callable[[Message, int], list[Message]]) -> str:
    path = rewrite(recorded, tmp_path / "bad.mcap", fault)
    out = tmp_path / "shards"
    with pytest.raises(DatasetError) as err:
        slice_sessions(SliceConfig((path,), out, (10.0,)), warn=lambda line: None)
    assert not out.exists()  # nothing written
    (line,) = str(err.value).splitlines()
    assert str(path) in line
    return line


def test_slice_refuses_a_session_whose_wrench_holds_nan(recorded: Path, tmp_path: Path) -> None:
    def nan(m: Message, first: int) -> list[Message]:
        if m.topic == WRENCH and between(m, first, 10.0, 10.01):
            m.msg.wrench.force.y = math.nan
        return [m]

    line = _refused(recorded, tmp_path, nan)
    assert "/wrench holds 2 NaN or infinite samples" in line and "refused" in line


def test_slice_refuses_a_session_whose_second_camera_never_sends_a_frame(recorded: Path, tmp_path: Path) -> None:
    line = _refused(recorded, tmp_path, lambda m, first: [] if m.topic == SCENE_IMAGE else [m])
    assert "camera 'scene' never sends a frame on /camera/scene/image/compressed" in line


def test_slice_refuses_inputs_that_differ_in_their_sensors(
    recorded: Path, tmp_path: Path, ros2_mcap: Callable[..., Path]
) -> None:
    from demotape.recorder import read_session

    # the same task as the sensor session's (its spec lists the camera), so it is the sensors that differ
    task_spec = read_session(recorded, ()).session["task_spec"]
    plain = ros2_mcap(frames=90, button=[(0, True)], session_id="b" * 32, metadata={"task_spec": task_spec})
    with pytest.raises(DatasetError, match="inputs differ in their sensors"):
        slice_sessions(SliceConfig((plain, rewrite(recorded, tmp_path / "s.mcap")), tmp_path / "out", (1.0,)))
    assert not (tmp_path / "out").exists()


# Shards of HEAD's slicer (before sensors) of these two inputs: the same Parquet bytes, the same manifest keys.
PLAIN_SHARDS = {
    "cup-0.2": (338, "ac29f261a43d441ef979619b4710b656ffd245b2654000cbfd3b01adfc2a9a5f"),
    "cup-10": (965, "e62a15e15978eb852c5b15341753560bdf71e3e05a7f420ad372b909ffb8364f"),
}
PLAIN_KEYS = [
    "format_version",
    "kind",
    "name",
    "created_at",
    "demotape_version",
    "command",
    "config",
    "task",
    "demo_minutes",
    "frames",
    "frames_train",
    "frames_val",
    "recorded_seconds",
    "corrections",
    "dropped",
    "image",
    "twist",
    "split",
    "sources",
    "files",
]


def test_a_shard_of_plain_sessions_is_byte_for_byte_what_it_was(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    a = ros2_mcap(frames=700, button=[(3, True), (300, False), (320, True), (690, False)], session_id="a" * 32)
    c = ros2_mcap(
        frames=300, start_ns=1_000_200_000_000, button=[(0, True)], session_id="c" * 32, skip_twists=(4, 5, 6, 7, 8)
    )
    slice_sessions(SliceConfig((a, c), tmp_path / "out", (0.2, 10.0)), warn=lambda line: None)
    for name, (rows, digest) in PLAIN_SHARDS.items():
        shard = Shard(tmp_path / "out" / name, verify=True)
        assert list(shard.manifest) == PLAIN_KEYS and "sensors" not in shard.summary()
        assert [(f.rows, f.sha256) for f in shard.meta.files] == [(rows, digest)]


def test_parts_written_a_chunk_at_a_time_equal_one_whole_write(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    n = 5000  # two parts of more than one chunk (2048 rows) each
    rng = np.random.default_rng(0)
    columns = {f.name: pa.array(np.zeros(n), f.type) if pa.types.is_floating(f.type) else None for f in SCHEMA}
    columns |= {
        "stamp_ns": pa.array(np.arange(n, dtype=np.int64)),
        "demo_clock_ns": pa.array(np.arange(n, dtype=np.int64)),
        "session_id": pa.array(["s"] * n),
        "demo_index": pa.array(np.zeros(n, np.int32)),
        "split": pa.array(["train"] * n),
        "origin": pa.array(["demo"] * n),
        "image": pa.array([rng.bytes(int(k)) for k in rng.integers(100, 400, n)], pa.binary()),
    }
    table = pa.table({f.name: columns[f.name] for f in SCHEMA}, schema=SCHEMA)
    monkeypatch.setattr(_write, "MAX_FILE_BYTES", 800_000)  # parts of about 2550 rows: two chunks each
    from demotape.dataset.shard import ShardManifest

    manifest = ShardManifest(1, "demotape.shard", "t", "", "", [], {}, 0.0, n, n, 0, 0.0, {}, {}, {}, {}, [])
    write_shard(tmp_path / "t", TableRows(table), manifest, force=False)
    parts = sorted((tmp_path / "t").glob("*.parquet"))
    assert len(parts) == 2
    start = 0
    for part in parts:  # each part byte for byte what writing its rows as one table gives
        rows = pq.read_metadata(part).num_rows
        whole = tmp_path / "whole.parquet"
        pq.write_table(table.slice(start, rows), whole, compression=_write._compression(SCHEMA), row_group_size=512)
        assert part.read_bytes() == whole.read_bytes()
        start += rows
    assert start == n


def test_dataset_info_shows_the_sensors(sliced: tuple[Path, Shard], capsys: pytest.CaptureFixture[str]) -> None:
    from demotape.cli import main

    _, shard = sliced
    assert shard.summary()["sensors"] == shard.manifest["sensors"]
    assert main(["dataset", "info", str(shard.path)]) == 0
    out = capsys.readouterr().out
    assert "camera scene: image_scene 96x72 at 15.0 Hz (world mount" in out
    assert "wrench: wrench_fx, wrench_fy, wrench_fz, wrench_tx, wrench_ty, wrench_tz [N, N m] in tool0" in out
    assert "gripper: gripper, gripper_opening" in out


def test_a_broken_frame_of_a_second_camera_gives_way_to_the_whole_one_before(recorded: Path, tmp_path: Path) -> None:
    broken: list[int] = []

    def truncate(m: Message, first: int) -> list[Message]:  # one scene frame cut in half (no JPEG end marker)
        if m.topic == SCENE_IMAGE and between(m, first, 16.0, 16.06):
            broken.append(m.stamp)
            m.msg.data = m.msg.data[: len(m.msg.data) // 2]
        return [m]

    path = rewrite(recorded, tmp_path / "broken.mcap", truncate)
    slice_sessions(SliceConfig((path,), tmp_path / "out", (10.0,)), warn=lambda line: None)
    table = Shard(tmp_path / "out" / "cup-10").table(["stamp_ns", "image_scene_stamp_ns"])
    stamps, scene = (np.array(table.column(c).to_pylist()) for c in ("stamp_ns", "image_scene_stamp_ns"))
    (bad,) = broken
    # in integer ns: a float sum at ~1.8e18 ns rounds to 256 ns and would let the next frame's rows in
    after = (stamps >= bad) & (stamps < bad + round(1e9 / SCENE_CAMERA.rate_hz))
    assert after.any() and bad not in scene
    older = bad - scene[after]  # the frame before: one period (66.7 ms) older
    assert np.all((older > 0.9e9 / SCENE_CAMERA.rate_hz) & (older < 1.1e9 / SCENE_CAMERA.rate_hz))
