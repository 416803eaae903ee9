"""A shard's columns for the sensors beyond the wrist camera, and the manifest's `sensors` entry.

The rule (docs/dataset.md): a row is a wrist camera frame; each sensor's column holds the sample in force at the
row's stamp, the latest at or before it. The columns are there only where the inputs have the sensor, so a
shard of inputs without sensors is what it was. (The slicer's own, fuller version is the dataset engineer's,
in parallel for #44; this one serves the LeRobot import until it lands.)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pyarrow as pa

from demotape.robot.types import WRENCH_AXES

from ._sensor_input import SensorInput
from .errors import DatasetError

I64 = npt.NDArray[np.int64]
WRENCH_COLUMNS = tuple(f"wrench_{a}" for a in WRENCH_AXES)
GRIPPER_COLUMN = "gripper"
OPENING_COLUMN = "gripper_opening"
RULE = "latest at or before the row's stamp"
# A camera entry's keys copied from the input's `cameras` metadata (docs/format.md).
_CAMERA_KEYS = ("width", "height", "fovy_deg", "rate_hz", "mount", "position", "look_at", "optical_quat_xyzw")


def _describe(sensors: SensorInput | None) -> str:
    return "no sensors beyond the wrist camera" if sensors is None else sensors.describe()


def same_sensors(inputs: Sequence[Any]) -> SensorInput | None:
    """The first input's sensors, every input having the same ones; None where none has any.

    Raises:
        DatasetError: the inputs differ in their sensors (one line naming two that differ).
    """
    first = inputs[0]
    names = first.sensors.names() if first.sensors is not None else ((), False, False, False)
    for d in inputs[1:]:
        if (d.sensors.names() if d.sensors is not None else ((), False, False, False)) != names:
            raise DatasetError(
                f"inputs differ in their sensors: {first.path} has {_describe(first.sensors)}, {d.path} has "
                f"{_describe(d.sensors)}; slice them into separate shards"
            )
    return first.sensors


def _latest(stamps: I64, query: I64, what: str, path: object) -> I64:
    k = np.searchsorted(stamps, query, side="right").astype(np.int64) - 1
    if (k < 0).any():
        raise DatasetError(f"{path}: {what} has no sample at or before a frame's stamp")
    return k


def table_columns(inputs: Sequence[Any], source: I64, index: I64) -> dict[str, pa.Array]:
    """The sensor columns of the rows (input `source`, frame `index`), after today's; {} without sensors.

    Raises:
        DatasetError: the inputs differ in their sensors, or a row comes before a sensor's first sample.
    """
    first = same_sensors(inputs)
    if first is None:
        return {}
    cams, wrench, gripper, opening = first.names()
    n = len(source)
    images: dict[str, list[bytes | None]] = {c: [None] * n for c in cams}
    stamps = {c: np.zeros(n, np.int64) for c in cams}
    vectors = {"wrench": np.zeros((n, 6)), "gripper": np.zeros((n, 1)), "opening": np.zeros((n, 1))}
    for s, d in enumerate(inputs):
        rows = np.flatnonzero(source == s)
        at = d.image_stamps[index[rows]]
        for c in cams:
            camera = d.sensors.cameras[c]
            k = _latest(camera.stamps, at, f"camera {c}", d.path)
            for r, i in zip(rows.tolist(), k.tolist(), strict=True):
                images[c][r] = camera.images[i]
            stamps[c][rows] = camera.stamps[k]
        for part, has in (("wrench", wrench), ("gripper", gripper), ("opening", opening)):
            series = getattr(d.sensors, part)
            if has:
                vectors[part][rows] = series.values[_latest(series.stamps, at, f"the {part}", d.path)]
    out: dict[str, pa.Array] = {}
    for c in cams:
        out[f"image_{c}"] = pa.array(images[c], pa.binary())
        out[f"image_{c}_stamp_ns"] = pa.array(stamps[c], pa.int64())
    named = [*((col, vectors["wrench"][:, j]) for j, col in enumerate(WRENCH_COLUMNS))] * wrench
    named += [(GRIPPER_COLUMN, vectors["gripper"][:, 0])] * gripper + [
        (OPENING_COLUMN, vectors["opening"][:, 0])
    ] * opening
    out |= {col: pa.array(v.astype(np.float32), pa.float32()) for col, v in named}
    return out


def _size(jpeg: bytes | None) -> dict[str, int]:
    """{"width", "height"} [px] of a JPEG ({} where it does not decode)."""
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR) if jpeg else None
    return {} if image is None else {"width": int(image.shape[1]), "height": int(image.shape[0])}


def sensors_entry(inputs: Sequence[Any], table: pa.Table) -> dict[str, Any] | None:
    """The manifest's `sensors` (docs/dataset.md): the other cameras, the wrench with its training-split stats,
    the gripper; None without sensors."""
    first = same_sensors(inputs)
    if first is None:
        return None
    cams, wrench, gripper, opening = first.names()
    cameras = []
    for c in cams:
        spec = first.cameras[c].spec
        size = _size(table.column(f"image_{c}")[0].as_py()) if table.num_rows else {}
        entry: dict[str, Any] = {"name": c, "column": f"image_{c}", "stamp_column": f"image_{c}_stamp_ns"}
        cameras.append(entry | {k: spec.get(k, size.get(k)) for k in _CAMERA_KEYS})
    entry_wrench = None
    if wrench:
        train = np.array([x == "train" for x in table.column("split").to_pylist()], dtype=bool)
        fit = np.stack([table.column(c).to_numpy() for c in WRENCH_COLUMNS], axis=1).astype(np.float64)
        fit = fit[train] if train.any() else fit
        entry_wrench = {"columns": list(WRENCH_COLUMNS), "frame": "tool0", "units": "N, N m", "rule": RULE}
        entry_wrench |= {"mean": fit.mean(axis=0).tolist(), "std": np.maximum(fit.std(axis=0), 1e-6).tolist()}
    columns = [c for c, has in ((GRIPPER_COLUMN, gripper), (OPENING_COLUMN, opening)) if has]
    return {"cameras": cameras, "wrench": entry_wrench, "gripper": {"columns": columns} if columns else None}
