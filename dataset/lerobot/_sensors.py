"""A shard's sensors as LeRobot features, both ways: which shard column goes to which camera feature, state
component and action component, and back.

The shard says what it holds in its manifest's `sensors` entry (cameras with their `column`, the wrench's and
the gripper's `columns`; absent from shards without sensors). The export lays them out as
(docs/dataset.md, "LeRobot"):

- `image` -> `observation.images.wrist`, `image_<camera>` -> `observation.images.<camera>`;
- `observation.state` = the pose (x, y, z, qx, qy, qz, qw), then the wrench (fx, fy, fz, tx, ty, tz), then
  `gripper_opening`, each where the shard has it;
- `action` = the twist (vx ... wz), then `gripper` for a gripper shard.

The import finds the same parts by their names in the features, so any LeRobot dataset that names its state
and action components so is read the same way.
"""

from __future__ import annotations

import re
from typing import Any, NamedTuple

from demotape.robot import TWIST_AXES
from demotape.robot.types import WRENCH_AXES

from .._write import POSE_COLUMNS
from ..errors import DatasetError
from . import _spec as spec

WRENCH_NAMES = WRENCH_AXES  # observation.state's names for the wrench: fx, fy, fz, tx, ty, tz
OPENING_NAME = "gripper_opening"  # observation.state's name for the measured opening [m]
GRIPPER_NAME = "gripper"  # action's name for the gripper command in [0, 1]
WRIST = "wrist"  # the wrist camera's name: the shard's `image` column
IMAGE_COLUMN = "image"
_NAME = re.compile(r"[^a-z0-9_-]+")


class Component(NamedTuple):
    """One component of a LeRobot vector feature: its name there and the shard column it comes from."""

    name: str
    column: str


class Camera(NamedTuple):
    """A camera: its name, its shard column (JPEG bytes), its LeRobot feature key and the shard column of its
    frames' capture stamps (None for the wrist camera: the row's own `stamp_ns`)."""

    name: str
    column: str
    key: str
    stamp_column: str | None = None


class ExportLayout(NamedTuple):
    """What an export writes beyond the defaults.

    Attributes:
        cameras: the wrist camera first, then the manifest's cameras in its order.
        state: observation.state's components in order (empty: no state feature).
        action: action's components in order (the twist, then the gripper command where there is one).
        sensors: the manifest's `sensors` entry as stored; None for a shard without sensors.
    """

    cameras: tuple[Camera, ...]
    state: tuple[Component, ...]
    action: tuple[Component, ...]
    sensors: dict[str, Any] | None


def vector_names(wrench: bool, gripper: bool) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The names of an export's `observation.state` and `action` components, in order, for a rig with or
    without a wrist wrench and a gripper: what `export_layout` writes for such a shard, for a reader (a
    Gymnasium env's `agent_pos`, lab/gym) that must lay its vectors out the same way."""
    state = (*POSE_COLUMNS, *(WRENCH_NAMES if wrench else ()), *((OPENING_NAME,) if gripper else ()))
    return state, (*TWIST_AXES, *((GRIPPER_NAME,) if gripper else ()))


def camera_key(name: str) -> str:
    """The LeRobot feature of camera `name` (`observation.images.<name>`)."""
    return f"{spec.CAMERA_PREFIX}{name}"


def camera_name(key: str) -> str:
    """The camera name a LeRobot image feature stands for: the key after `observation.images.`, or the whole
    key, lowercased with anything but letters, digits, - and _ turned into _ (a shard column name)."""
    tail = key.removeprefix(spec.CAMERA_PREFIX)
    return _NAME.sub("_", tail.lower()).strip("_") or "camera"


def _columns(entry: Any, what: str, count: int) -> list[str]:
    columns = entry.get("columns") if isinstance(entry, dict) else None
    if not (isinstance(columns, list) and len(columns) == count and all(isinstance(c, str) for c in columns)):
        raise DatasetError(f"the shard manifest's sensors.{what} needs {count} column names, got {columns!r}")
    return columns


def export_layout(sensors: Any, pose: bool, columns: list[str]) -> ExportLayout:
    """The layout of a shard's export.

    Args:
        sensors: the manifest's `sensors` entry (None: a shard without sensors).
        pose: whether every row has a pose (only then is it part of the state: LeRobot has no missing values).
        columns: the shard's column names.

    Raises:
        DatasetError: a `sensors` entry that is malformed or names a column the shard lacks.
    """
    cameras = [Camera(WRIST, IMAGE_COLUMN, spec.IMAGE_KEY)]
    state = [Component(n, f"pose_{n}") for n in POSE_COLUMNS] if pose else []
    action = [Component(n, n) for n in TWIST_AXES]
    if sensors is not None:
        if not isinstance(sensors, dict):
            raise DatasetError(f"the shard manifest's sensors is {type(sensors).__name__}, not an object")
        for c in sensors.get("cameras") or []:
            if not (isinstance(c, dict) and isinstance(c.get("name"), str) and isinstance(c.get("column"), str)):
                raise DatasetError(f"the shard manifest's sensors.cameras entry {c!r} needs a name and a column")
            if c["column"] != IMAGE_COLUMN:  # the wrist camera, where a manifest lists it too
                stamp = c.get("stamp_column") if isinstance(c.get("stamp_column"), str) else None
                cameras.append(Camera(c["name"], c["column"], camera_key(c["name"]), stamp))
        if sensors.get("wrench") is not None:
            state += [
                Component(n, c) for n, c in zip(WRENCH_NAMES, _columns(sensors["wrench"], "wrench", 6), strict=True)
            ]
        if sensors.get("gripper") is not None:
            command, opening = _columns(sensors["gripper"], "gripper", 2)
            state.append(Component(OPENING_NAME, opening))
            action.append(Component(GRIPPER_NAME, command))
    needed = [c.column for c in cameras] + [c.stamp_column for c in cameras if c.stamp_column]
    needed += [p.column for p in (*state, *action)]
    missing = [c for c in needed if c not in columns]
    if missing:
        raise DatasetError(f"the shard has no column {', '.join(missing)} (its manifest's sensors name them)")
    return ExportLayout(tuple(cameras), tuple(state), tuple(action), sensors)


class Found(NamedTuple):
    """The sensor parts found in a LeRobot dataset's features, as indices into their feature.

    Attributes:
        pose: the indices of x ... qw in observation.state, or None.
        wrench: the indices of fx ... tz in observation.state, or None.
        opening: the index of gripper_opening in observation.state, or None.
        gripper: the index of gripper in the action, or None.
    """

    pose: list[int] | None
    wrench: list[int] | None
    opening: int | None
    gripper: int | None


def _indices(names: list[str], wanted: tuple[str, ...]) -> list[int] | None:
    return [names.index(n) for n in wanted] if all(n in names for n in wanted) else None


def find_parts(state_names: list[str] | None, action_names: list[str] | None) -> Found:
    """Which of observation.state's and action's components are the pose, the wrench, the opening and the
    gripper command, by their names (None where a feature has no names)."""
    state, action = state_names or [], action_names or []
    return Found(
        _indices(state, tuple(POSE_COLUMNS)),
        _indices(state, WRENCH_NAMES),
        state.index(OPENING_NAME) if OPENING_NAME in state else None,
        action.index(GRIPPER_NAME) if GRIPPER_NAME in action else None,
    )
