"""A LeRobotDataset v3.0 as one slice input (`InputData`): each episode a demo, on one clock from 0."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from demotape.robot.task.load import Task

from .._inputs import InputData
from ..errors import DatasetError
from ..task import entry_task, legacy_task
from . import _read as read
from . import _spec as spec
from ._import_sensors import SensorFrames, read_record, read_sensors
from ._sensors import Found, find_parts


def _clock(data_episode: np.ndarray, timestamps: np.ndarray, fps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps [ns] of every frame, and the record-button changes that make each episode one demo.

    Episode e starts a frame period after e - 1's last frame plus a period (where its button goes off).
    """
    period = round(1e9 / fps)
    relative = np.round(timestamps.astype(np.float64) * 1e9).astype(np.int64)
    stamps = np.zeros(len(relative), np.int64)
    button_stamps, button_on = [], []
    offset = 0
    for e in np.unique(data_episode):
        mine = data_episode == e
        stamps[mine] = offset + relative[mine] - relative[mine].min()
        last = int(stamps[mine].max())
        button_stamps += [offset, last + period // 2]
        button_on += [True, False]
        offset = last + 2 * period
    return stamps, np.asarray(button_stamps, np.int64), np.asarray(button_on, bool)


def _vectors(data: pa.Table, key: str) -> np.ndarray:
    """A list-valued column as an (N, D) float64 array."""
    return np.asarray(data.column(key).combine_chunks().flatten(), np.float64).reshape(data.num_rows, -1)


def _images(path: Path, info: dict[str, Any], key: str, episodes: pa.Table, data: pa.Table) -> list[bytes | None]:
    """Each frame's camera image as JPEG, from the Parquet's image column or the video files."""
    if info["features"][key]["dtype"] == "image":
        return read.stored_images(data.column(key))
    return read.video_images(path, info, key, episodes, data)


def _task(path: Path) -> Task:
    """The task a demotape export records in meta/demotape.json; the cup task for any other dataset."""
    try:
        record = json.loads((path / spec.DEMOTAPE).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return legacy_task()  # not a demotape export (or its record is unreadable): LeRobot's files are what counts
    entry = record.get("task") if isinstance(record, dict) else None
    if not (isinstance(entry, dict) and isinstance(entry.get("spec"), dict)):
        return legacy_task()
    return entry_task(entry, str(path / spec.DEMOTAPE))


def _frames(
    path: Path, info: dict[str, Any], episodes: pa.Table, data: pa.Table, keys: list[str], stamps: np.ndarray
) -> SensorFrames:
    """What the sensors are read from (the action left empty: the caller has it)."""
    state = _vectors(data, spec.STATE_KEY) if spec.STATE_KEY in data.column_names else None
    cameras = {k: _images(path, info, k, episodes, data) for k in keys}
    return SensorFrames(stamps, data.column("episode_index").to_numpy(), state, np.zeros((data.num_rows, 0)), cameras)


def _columns(feats: dict[str, Any], action_key: str, cameras: list[str], found: Found, flag: bool) -> list[str]:
    """The data files' columns an input reads: the defaults, the action, the state where a part of it is
    used, the flag and the cameras stored as images (video frames are in the mp4s)."""
    columns = ["episode_index", "frame_index", "timestamp", action_key]
    columns += [spec.STATE_KEY] * (spec.STATE_KEY in feats and any(part is not None for part in found[:3]))
    columns += [spec.INTERVENTION_KEY] * flag + [k for k in cameras if feats[k]["dtype"] == "image"]
    return list(dict.fromkeys(columns))


def read_lerobot(path: Path, image_flag: str | None = None, action_flag: str | None = None) -> InputData:
    """Reads and decodes a LeRobot v3.0 dataset directory as a slice input (see `_read`).

    Args:
        path: the dataset directory.
        image_flag: the camera feature of the shard's `image` (--lerobot-image); the others become
            `image_<name>` columns.
        action_flag: the twist feature, optionally with its components (--lerobot-action).

    Raises:
        DatasetError: not a v3.0 dataset, a feature missing, an action that is not a twist, unreadable files.
    """
    info = read.load_info(path)
    feats = info["features"]
    image_key = read.choose_image(path, feats, image_flag)
    others = [k for k, f in feats.items() if spec.is_visual(f) and k != image_key]
    action_key, components = read.choose_action(path, feats, action_flag)
    state = feats.get(spec.STATE_KEY)
    found = find_parts(read._names(state) if state else None, read._names(feats[action_key]))
    is_pose = found.pose is not None
    flag = feats.get(spec.INTERVENTION_KEY, {}).get("dtype") == "bool"
    episodes = read.read_episodes(path)
    data = read.read_frames(path, info, episodes, _columns(feats, action_key, [image_key, *others], found, flag))
    if data.num_rows == 0:
        raise DatasetError(f"{path}: no frames")
    episode = data.column("episode_index").to_numpy()
    stamps, button_stamps, button_on = _clock(episode, data.column("timestamp").to_numpy(), info["fps"])
    images = _images(path, info, image_key, episodes, data)
    action = _vectors(data, action_key)
    frames = _frames(path, info, episodes, data, others, stamps)._replace(action=action)
    sensors = read_sensors(found, frames, read_record(path, spec.DEMOTAPE))
    bad = sum(im is None for im in images)
    warnings = [] if is_pose or state is None else [f"{spec.STATE_KEY} is not the ee pose {spec.STATE_NAMES}; no pose"]
    warnings += [f"{bad} images do not decode; dropped"] * (bad > 0)
    poses = _vectors(data, spec.STATE_KEY)[:, found.pose] if found.pose is not None else np.zeros((0, 7))
    return InputData(
        path=path,
        kind="lerobot",
        session_id=hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:32],
        sha256=read.dataset_sha256(path),
        image_topic=image_key,
        twist_topic=action_flag or action_key,
        pose_topic=spec.STATE_KEY if is_pose else None,
        button_topic=None,
        image_stamps=stamps,
        images=images,
        twist_stamps=stamps,
        twists=action[:, components],
        pose_stamps=stamps if is_pose else np.zeros(0, np.int64),
        poses=poses,
        button_stamps=button_stamps,
        button_on=button_on,
        end_ns=int(stamps.max()) + round(1e9 / info["fps"]),
        dropped={"bad_image": bad} if bad else {},
        warnings=warnings,
        corrections=data.column(spec.INTERVENTION_KEY).to_numpy(zero_copy_only=False).astype(bool) if flag else None,
        task=_task(path),
        sensors=sensors,
    )
