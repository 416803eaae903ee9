"""A shard's columns for the sensors beyond the wrist camera, and the manifest's `sensors` entry.

The rule (docs/dataset.md, "Sensors"): a row is a wrist camera frame; each sensor's column holds the sample in
force at the row's stamp, the latest at or before it (what the control loop had read at that tick; a camera's
latest whole frame). A row without one (before a sensor's first sample) is dropped as `no_sensor`. The columns
are there only where the inputs have the sensor, so a shard of sessions without sensors is what it was.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from demotape.recorder.topics import WRENCH_FRAME
from demotape.robot.types import WRENCH_AXES

from ._inputs import InputData
from ._sensor_input import SensorSeries
from .errors import DatasetError

I64 = npt.NDArray[np.int64]
WRENCH_COLUMNS = tuple(f"wrench_{a}" for a in WRENCH_AXES)
GRIPPER_COLUMN = "gripper"
OPENING_COLUMN = "gripper_opening"
RULE = "latest at or before the row's stamp"
# A camera entry's keys copied from the session's `cameras` metadata (docs/format.md).
_CAMERA_KEYS = ("width", "height", "fovy_deg", "rate_hz", "mount", "position", "look_at", "optical_quat_xyzw")


def image_column(camera: str) -> str:
    """The column of a camera's JPEG bytes (`image_NAME`)."""
    return f"image_{camera}"


def stamp_column(camera: str) -> str:
    """The column of a camera's frame capture stamps [ns] (`image_NAME_stamp_ns`)."""
    return f"image_{camera}_stamp_ns"


@dataclass(frozen=True)
class ShardSensors:
    """What a shard's rows carry beyond the wrist camera, the twist and the pose (every input the same).

    Attributes:
        cameras: the other cameras, in the inputs' order.
        wrench: the wrench columns.
        gripper: the gripper command column.
        opening: the gripper opening column.
    """

    cameras: tuple[str, ...]
    wrench: bool
    gripper: bool
    opening: bool

    def keys(self) -> list[str]:
        """The sensors' names as `indices` gives them: `camera:NAME`, `wrench`, `gripper`, `opening`."""
        named = [k for k, has in (("wrench", self.wrench), ("gripper", self.gripper), ("opening", self.opening)) if has]
        return [f"camera:{c}" for c in self.cameras] + named

    def fields(self) -> list[pa.Field]:
        """Their Parquet columns, after today's."""
        out = []
        for c in self.cameras:
            out += [pa.field(image_column(c), pa.binary()), pa.field(stamp_column(c), pa.int64())]
        out += [pa.field(c, pa.float32()) for c in WRENCH_COLUMNS] if self.wrench else []
        out += [pa.field(GRIPPER_COLUMN, pa.float32())] if self.gripper else []
        out += [pa.field(OPENING_COLUMN, pa.float32())] if self.opening else []
        return out


def shard_sensors(inputs: Sequence[InputData]) -> ShardSensors | None:
    """The sensors of a shard of these inputs; None where none has any.

    Raises:
        DatasetError: the inputs differ in their sensors (one line naming two that differ).
    """
    first = inputs[0]
    for d in inputs[1:]:
        if _names(d) != _names(first):
            raise DatasetError(
                f"inputs differ in their sensors: {first.path} has {_describe(first)}, {d.path} has {_describe(d)}; "
                "slice them into separate shards"
            )
    if first.sensors is None:
        return None
    cameras, wrench, gripper, opening = first.sensors.names()
    return ShardSensors(cameras, wrench, gripper, opening)


def _names(d: InputData) -> tuple[tuple[str, ...], bool, bool, bool]:
    return ((), False, False, False) if d.sensors is None else d.sensors.names()


def _describe(d: InputData) -> str:
    return "no sensors beyond the wrist camera" if d.sensors is None else d.sensors.describe()


def _latest(stamps: I64, query: I64) -> I64:
    """Per query stamp, the index of the latest stamp at or before it; -1 where there is none."""
    return np.searchsorted(stamps, query, side="right").astype(np.int64) - 1


def indices(d: InputData, sensors: ShardSensors, stamps: I64) -> dict[str, I64]:
    """Per sensor key (`ShardSensors.keys`), the sample in force at each of `stamps` [ns] (-1: none yet)."""
    s = d.sensors
    assert s is not None
    series: dict[str, SensorSeries | None] = {"wrench": s.wrench, "gripper": s.gripper, "opening": s.opening}
    out = {f"camera:{c}": _latest(s.cameras[c].stamps, stamps) for c in sensors.cameras}
    for key in sensors.keys():  # noqa: SIM118 (ShardSensors.keys, not a dict)
        if not key.startswith("camera:"):
            found = series[key]
            assert found is not None
            out[key] = _latest(found.stamps, stamps)
    return out


def _stats(values: npt.NDArray[np.float64]) -> tuple[list[float], list[float]]:
    """Mean and std per column (std floored at 1e-6, as the twist's)."""
    if not len(values):
        return [0.0] * values.shape[1], [1.0] * values.shape[1]
    return values.mean(axis=0).tolist(), np.maximum(values.std(axis=0), 1e-6).tolist()


def sensors_entry(
    sensors: ShardSensors, inputs: Sequence[InputData], wrench_train: npt.NDArray[np.float64], sizes: dict[str, Any]
) -> dict[str, Any]:
    """The manifest's `sensors` (docs/dataset.md): the other cameras, the wrench and its training-split stats
    (`wrench_train`: the train rows' wrench columns), the gripper.

    Args:
        sensors: the shard's sensors.
        inputs: its inputs (the first one's metadata describes the cameras).
        wrench_train: (N, 6) the wrench of the train rows [N, N m].
        sizes: per camera, {"width", "height"} of its first row's frame [px] (where the metadata lacks them).
    """
    first = inputs[0].sensors
    assert first is not None
    cameras = []
    for c in sensors.cameras:
        spec = first.cameras[c].spec
        entry: dict[str, Any] = {"name": c, "column": image_column(c), "stamp_column": stamp_column(c)}
        entry |= {k: spec.get(k, sizes.get(c, {}).get(k)) for k in _CAMERA_KEYS}
        cameras.append(entry)
    wrench = None
    if sensors.wrench:
        mean, std = _stats(wrench_train)
        wrench = {"columns": list(WRENCH_COLUMNS), "frame": WRENCH_FRAME, "units": "N, N m", "rule": RULE}
        wrench |= {"mean": mean, "std": std}
    gripper_columns = [c for c, has in ((GRIPPER_COLUMN, sensors.gripper), (OPENING_COLUMN, sensors.opening)) if has]
    return {"cameras": cameras, "wrench": wrench, "gripper": {"columns": gripper_columns} if gripper_columns else None}
