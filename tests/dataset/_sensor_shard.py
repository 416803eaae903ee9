"""A shard with the sensor columns agreed for #44, built until the slicer writes them itself.

`sensor_shard` slices a `tests/_sensors.py` session with today's slicer, then adds what the slicer will add
(prompts' column contract, docs/dataset.md): `image_<camera>` (+ `_stamp_ns`), `wrench_fx` ... `wrench_tz`,
`gripper` and `gripper_opening`, each the latest message at or before the row's stamp, and the manifest's
`sensors` entry; the file's size and sha256 are written back so `Shard(verify=True)` reads it. Values come
from the recorded session through `recorder.read_session`, so a reader's output can be held against
`wrench_at` / `opening_at` too.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.recorder import read_session
from demotape.recorder import topics as session_topics
from demotape.robot.types import WRENCH_AXES

WRENCH_COLUMNS = tuple(f"wrench_{a}" for a in WRENCH_AXES)


def _latest(stamps: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Per `at` stamp, the index of the latest of `stamps` at or before it (-1: none)."""
    return np.searchsorted(stamps, at, side="right") - 1


def _camera_columns(rec: object, name: str, at: np.ndarray) -> dict[str, pa.Array]:
    read = rec.topics[session_topics.camera_image(name).name]  # type: ignore[attr-defined]
    k = _latest(read.stamps, at)
    assert (k >= 0).all(), f"camera {name} has no frame at or before a row"
    return {
        f"image_{name}": pa.array([read.payloads[i] for i in k], pa.binary()),
        f"image_{name}_stamp_ns": pa.array(read.stamps[k], pa.int64()),
    }


def _value_column(rec: object, topic: str, at: np.ndarray, component: int = 0) -> pa.Array:
    read = rec.topics[topic]  # type: ignore[attr-defined]
    k = _latest(read.stamps, at)
    assert (k >= 0).all(), f"{topic} has no message at or before a row"
    return pa.array(read.values[k, component].astype(np.float32), pa.float32())


def _manifest_sensors(cameras: list[dict], wrench: bool, gripper: bool, table: pa.Table) -> dict:
    out: dict = {"cameras": [], "wrench": None, "gripper": None}
    for c in cameras:
        keys = ("name", "width", "height", "fovy_deg", "rate_hz", "mount", "position", "look_at", "optical_quat_xyzw")
        entry = {k: c[k] for k in keys}
        out["cameras"].append({**entry, "column": f"image_{c['name']}", "stamp_column": f"image_{c['name']}_stamp_ns"})
    if wrench:
        values = np.stack([table.column(c).to_numpy() for c in WRENCH_COLUMNS], axis=1).astype(np.float64)
        out["wrench"] = {
            "columns": list(WRENCH_COLUMNS),
            "frame": "tool0",
            "units": "N, N m",
            "rule": "the latest /wrench sample at or before the row's stamp",
            "mean": values.mean(axis=0).tolist(),
            "std": values.std(axis=0).tolist(),
        }
    if gripper:
        out["gripper"] = {"columns": ["gripper", "gripper_opening"]}
    return out


def add_sensor_columns(shard_path: Path, session_path: Path, wrench: bool = True, gripper: bool = True) -> Path:
    """Adds the sensor columns and manifest entry of `session_path`'s sensors to the shard (in place)."""
    shard = Shard(shard_path)
    (part,) = shard.files
    table = pq.read_table(part)
    at = table.column("stamp_ns").to_numpy()
    rec = read_session(session_path)
    cameras = json.loads(rec.session.get("cameras", "[]"))
    for c in cameras:
        for name, column in _camera_columns(rec, c["name"], at).items():
            table = table.append_column(name, column)
    if wrench:
        for k, name in enumerate(WRENCH_COLUMNS):
            table = table.append_column(name, _value_column(rec, session_topics.WRENCH.name, at, k))
    if gripper:
        table = table.append_column("gripper", _value_column(rec, session_topics.GRIPPER_COMMAND.name, at))
        table = table.append_column("gripper_opening", _value_column(rec, session_topics.GRIPPER_STATE.name, at))
    rewrite(shard_path, table, _manifest_sensors(cameras, wrench, gripper, table))
    return shard_path


def rewrite(shard_path: Path, table: pa.Table, sensors: dict | None = None) -> None:
    """Writes `table` as the shard's one file, and its size, sha256 (and `sensors`, if given) in the manifest."""
    shard = Shard(shard_path)
    (part,) = shard.files
    pq.write_table(table, part, compression="zstd", row_group_size=512)
    manifest = dict(shard.manifest)
    if sensors is not None:
        manifest["sensors"] = sensors
    data = part.read_bytes()
    manifest["files"] = [
        {"name": part.name, "rows": table.num_rows, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    ]
    (shard_path / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")


def sensor_shard(
    session_path: Path, out_dir: Path, wrench: bool = True, gripper: bool = True, **slice_kw: object
) -> Path:
    """The session sliced whole, with the sensor columns: added here where the slicer does not write them yet."""
    config = SliceConfig((session_path,), out_dir, (1000.0,), **slice_kw)  # type: ignore[arg-type]
    (summary,) = slice_sessions(config, warn=lambda line: None)
    if "sensors" in Shard(summary.path).manifest:  # a slicer that writes the sensor columns itself
        return summary.path
    return add_sensor_columns(summary.path, session_path, wrench, gripper)
