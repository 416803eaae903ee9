"""A LeRobot dataset's sensors beyond the wrist camera, read back into the shard's sensor columns.

The cameras other than the one `image` takes become `image_<name>` (their frames per LeRobot frame) and
`image_<name>_stamp_ns`; the state's `fx` ... `tz` become `wrench_fx` ... `wrench_tz`, its `gripper_opening`
`gripper_opening`, the action's `gripper` `gripper`. Each value stands at its frame's stamp, so the slicer's
rule (the latest at or before a row) gives each row its own frame's. A demotape export's meta/demotape.json
gives back what LeRobot does not keep: each camera's metadata and the age of each camera frame at its row
(an export of a 15 Hz camera beside the 30 Hz wrist camera repeats a frame, and says how old it was).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from .._sensor_columns import SensorColumn
from ..errors import DatasetError
from ._sensors import OPENING_NAME, WRENCH_NAMES, Found, camera_name

WRENCH_COLUMNS = tuple(f"wrench_{n}" for n in WRENCH_NAMES)  # the shard's wrench columns (docs/dataset.md)
GRIPPER_COLUMN = "gripper"
OPENING_COLUMN = OPENING_NAME
_CAMERA_KEYS = ("width", "height", "fovy_deg", "rate_hz", "mount", "position", "look_at", "optical_quat_xyzw")
_WRENCH_RULE = "the LeRobot frame's own value"


class SensorFrames(NamedTuple):
    """What the sensor columns are built from: the frames' stamps [ns] and episode, the state and action
    vectors (N, D) and the frames of each other camera (feature key -> JPEG per frame)."""

    stamps: npt.NDArray[np.int64]
    episode: npt.NDArray[np.int64]
    state: npt.NDArray[np.float64] | None
    action: npt.NDArray[np.float64]
    cameras: dict[str, list[bytes | None]]


def _camera_ages(record: dict[str, Any] | None, frames: SensorFrames, name: str) -> npt.NDArray[np.int64]:
    """Per frame, how much older than its row the export's camera frame was [ns] (0 where the record does
    not say, or does not fit these frames)."""
    ages = np.zeros(len(frames.stamps), np.int64)
    episodes = record.get("episodes") if isinstance(record, dict) else None
    if not isinstance(episodes, list):
        return ages
    for e, entry in enumerate(episodes):
        mine = np.flatnonzero(frames.episode == e)
        rows = np.asarray(entry.get("stamp_ns") or [], np.int64)
        cams = np.asarray((entry.get("camera_stamp_ns") or {}).get(name) or [], np.int64)
        if len(rows) == len(cams) == len(mine):
            ages[mine] = rows - cams
    return ages


def _camera_entry(record: dict[str, Any] | None, name: str, shape: list[int]) -> dict[str, Any]:
    """The manifest's entry of camera `name`: the export's record of it, else its size alone."""
    sensors = record.get("sensors") if isinstance(record, dict) else None
    known = next((c for c in (sensors or {}).get("cameras") or [] if c.get("name") == name), None)
    entry: dict[str, Any] = {"name": name}
    for key in _CAMERA_KEYS:
        entry[key] = known.get(key) if known else {"width": shape[1], "height": shape[0]}.get(key)
    return {**entry, "column": f"image_{name}", "stamp_column": f"image_{name}_stamp_ns"}


def _wrench_entry(record: dict[str, Any] | None, values: npt.NDArray[np.float32]) -> dict[str, Any]:
    sensors = record.get("sensors") if isinstance(record, dict) else None
    known = (sensors or {}).get("wrench") or {}
    return {
        "columns": list(WRENCH_COLUMNS),
        "frame": known.get("frame"),
        "units": known.get("units", "N, N m"),
        "rule": known.get("rule", _WRENCH_RULE),
        "mean": values.astype(np.float64).mean(axis=0).tolist(),
        "std": values.astype(np.float64).std(axis=0).tolist(),
    }


def sensor_columns(
    found: Found, frames: SensorFrames, shapes: dict[str, list[int]], record: dict[str, Any] | None
) -> tuple[dict[str, SensorColumn], dict[str, Any] | None]:
    """The sensor columns of a LeRobot input and the manifest's `sensors` entry they make (None: none).

    Args:
        found: where the wrench, opening and gripper are in the state and action.
        frames: the input's frames.
        shapes: each other camera's feature shape, by key.
        record: the dataset's meta/demotape.json, None where it has none.
    """
    stamps = frames.stamps
    out: dict[str, SensorColumn] = {}
    cameras = []
    for key, images in frames.cameras.items():
        name = camera_name(key)
        if f"image_{name}" in out:
            raise DatasetError(f"{key} and another camera feature both make the shard column image_{name}")
        out[f"image_{name}"] = SensorColumn(stamps, images, pa.binary())
        out[f"image_{name}_stamp_ns"] = SensorColumn(stamps, stamps - _camera_ages(record, frames, name), pa.int64())
        cameras.append(_camera_entry(record, name, shapes[key]))
    wrench = None
    if found.wrench is not None and frames.state is not None:
        values = frames.state[:, found.wrench].astype(np.float32)
        for k, column in enumerate(WRENCH_COLUMNS):
            out[column] = SensorColumn(stamps, values[:, k], pa.float32())
        wrench = _wrench_entry(record, values)
    gripper = []
    if found.gripper is not None:
        out[GRIPPER_COLUMN] = SensorColumn(stamps, frames.action[:, found.gripper].astype(np.float32), pa.float32())
        gripper.append(GRIPPER_COLUMN)
    if found.opening is not None and frames.state is not None:
        out[OPENING_COLUMN] = SensorColumn(stamps, frames.state[:, found.opening].astype(np.float32), pa.float32())
        gripper.append(OPENING_COLUMN)
    if not out:
        return out, None
    return out, {"cameras": cameras, "wrench": wrench, "gripper": {"columns": gripper} if gripper else None}


def read_record(path: Path, name: str) -> dict[str, Any] | None:
    """meta/demotape.json as a dict, None where there is none or it is unreadable (LeRobot's files count)."""
    import json

    try:
        record = json.loads((path / name).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return record if isinstance(record, dict) else None
