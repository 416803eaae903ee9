"""A LeRobot dataset's sensors beyond the wrist camera, read back as a slice input's `SensorInput`.

The camera features other than the one `image` takes become cameras (their frames per LeRobot frame, named
for the key: `observation.images.scene` -> `scene`, a shard's `image_scene`); the state's `fx` ... `tz` the
wrench, its `gripper_opening` the opening, the action's `gripper` the gripper command. Each value stands at
its frame's stamp, so the slicer's rule (the latest at or before a row) gives each row its own frame's. A
demotape export's meta/demotape.json gives back what LeRobot does not keep: each camera's metadata and each
camera frame's capture time relative to its row (an export of a 15 Hz camera beside the 30 Hz wrist camera
repeats a frame, and says how old it was).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .._sensor_input import CameraInput, SensorInput, SensorSeries
from ..errors import DatasetError
from ._sensors import Found, camera_name

_RECORD_ONLY = ("key", "column", "stamp_column")  # the export's own keys in a camera's record, not its spec


class SensorFrames(NamedTuple):
    """What the sensors are read from: the frames' stamps [ns] and episode, the state and action vectors
    (N, D) and the frames of each other camera (feature key -> JPEG per frame)."""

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


def _episode_floor(frames: SensorFrames) -> npt.NDArray[np.int64]:
    """Per frame, the earliest stamp its camera frame may have [ns]: just after the previous episode's last
    frame (an old frame at an episode's start must not be taken by the episode before it)."""
    floor = np.full(len(frames.stamps), np.iinfo(np.int64).min, np.int64)
    starts = np.flatnonzero(np.diff(frames.episode) != 0) + 1
    for k, a in enumerate(starts.tolist()):
        b = int(starts[k + 1]) if k + 1 < len(starts) else len(floor)
        floor[a:b] = frames.stamps[a - 1] + 1
    return floor


def _camera_spec(record: dict[str, Any] | None, name: str) -> dict[str, Any]:
    """Camera `name`'s metadata as the export recorded it ({} where it did not)."""
    sensors = record.get("sensors") if isinstance(record, dict) else None
    cameras = sensors.get("cameras") if isinstance(sensors, dict) else None
    known = next((c for c in cameras or [] if isinstance(c, dict) and c.get("name") == name), None)
    return {k: v for k, v in (known or {}).items() if k not in _RECORD_ONLY}


def _cameras(frames: SensorFrames, record: dict[str, Any] | None) -> dict[str, CameraInput]:
    """Each other camera, its frames stamped at their capture times (the row's, less the recorded age).

    Raises:
        DatasetError: two camera features that make one shard column name.
    """
    out: dict[str, CameraInput] = {}
    for key, images in frames.cameras.items():
        name = camera_name(key)
        if name in out:
            raise DatasetError(f"{key} and another camera feature both make the shard column image_{name}")
        stamps = np.maximum(frames.stamps - _camera_ages(record, frames, name), _episode_floor(frames))
        out[name] = CameraInput(name, stamps, images, _camera_spec(record, name))
    return out


def read_sensors(found: Found, frames: SensorFrames, record: dict[str, Any] | None) -> SensorInput | None:
    """The sensors of a LeRobot input (None where it has none beyond the camera, the twist and the pose).

    Args:
        found: where the wrench, opening and gripper are in the state and action.
        frames: the input's frames.
        record: the dataset's meta/demotape.json, None where it has none.
    """
    stamps, state, action = frames.stamps, frames.state, frames.action
    wrench = opening = None
    if state is not None:
        wrench = SensorSeries(stamps, state[:, found.wrench]) if found.wrench is not None else None
        opening = SensorSeries(stamps, state[:, [found.opening]]) if found.opening is not None else None
    gripper = SensorSeries(stamps, action[:, [found.gripper]]) if found.gripper is not None else None
    sensors = SensorInput(cameras=_cameras(frames, record), wrench=wrench, gripper=gripper, opening=opening)
    return sensors if any(sensors.names()) else None


def read_record(path: Path, name: str) -> dict[str, Any] | None:
    """meta/demotape.json as a dict, None where there is none or it is unreadable (LeRobot's files count)."""
    try:
        record = json.loads((path / name).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return record if isinstance(record, dict) else None
