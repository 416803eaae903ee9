"""What a `ShardDataset` loads when asked for more than the wrist camera and the twist (docs/dataset.md,
"Loading sensors"): several cameras' images, the state vector (the flange pose, the wrench, the gripper opening)
and the action with the gripper; each normalised by statistics over the shard's training rows, as the twist is.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from demotape.robot.task.rig import WRIST_CAMERA

from ._sensor_columns import GRIPPER_COLUMN, OPENING_COLUMN, WRENCH_COLUMNS
from ._write import POSE_COLUMNS, TWIST_COLUMNS
from .errors import DatasetError
from .shard import Shard

F32 = npt.NDArray[np.float32]


class SensorColumns(NamedTuple):
    """The columns an opted-in `ShardDataset` reads.

    Attributes:
        images: per camera asked for, its JPEG column (the wrist camera's is `image`).
        state: the state vector's columns, in order (empty without `state`).
        state_names: their names: x, y, z, qx, qy, qz, qw, then fx ... tz and gripper_opening where the shard has
            them (the LeRobot export's `observation.state` names).
        gripper: the action's 7th component's column (`gripper`), None where the shard has no gripper.
    """

    images: tuple[str, ...]
    state: tuple[str, ...]
    state_names: tuple[str, ...]
    gripper: str | None

    def read(self) -> list[str]:
        """Every column these need."""
        return [*self.images, *self.state, *((self.gripper,) if self.gripper else ())]

    @property
    def action_names(self) -> tuple[str, ...]:
        """The action's components: vx ... wz, then `gripper` where the shard has one."""
        return (*TWIST_COLUMNS, *((GRIPPER_COLUMN,) if self.gripper else ()))


def sensor_columns(shard: Shard, cameras: tuple[str, ...] | None, state: bool) -> SensorColumns:
    """The columns of `cameras` (None: the wrist camera's) and of the state, from the shard's manifest.

    Raises:
        DatasetError: a camera the shard does not have, or none at all (naming the ones it has).
    """
    listed = {c["name"]: c["column"] for c in (shard.meta.sensors or {}).get("cameras", [])}
    known = {WRIST_CAMERA: "image", **listed}
    names = (WRIST_CAMERA,) if cameras is None else tuple(cameras)
    unknown = [n for n in names if n not in known]
    if unknown or not names or len(set(names)) != len(names):
        raise DatasetError(
            f"{shard.path}: cameras must name each of its cameras at most once, got {list(names)}; "
            f"it has: {', '.join(known)}"
        )
    have = set(shard.table_columns())
    columns = [f"pose_{c}" for c in POSE_COLUMNS]
    names_out = list(POSE_COLUMNS)
    if state and set(WRENCH_COLUMNS) <= have:
        columns += WRENCH_COLUMNS
        names_out += [c[len("wrench_") :] for c in WRENCH_COLUMNS]
    if state and OPENING_COLUMN in have:
        columns.append(OPENING_COLUMN)
        names_out.append(OPENING_COLUMN)
    if not state:
        columns, names_out = [], []
    gripper = GRIPPER_COLUMN if GRIPPER_COLUMN in have else None
    return SensorColumns(tuple(known[n] for n in names), tuple(columns), tuple(names_out), gripper)


def _matrix(table: pa.Table, columns: tuple[str, ...]) -> npt.NDArray[np.float64]:
    if not columns:
        return np.zeros((table.num_rows, 0))
    return np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in columns], axis=1).astype(np.float64)


def train_stats(shard: Shard, columns: tuple[str, ...]) -> tuple[F32, F32]:
    """Mean and std of `columns` over the shard's train rows (all rows where none are), std at least 1e-6.

    Raises:
        DatasetError: a training row without a value (NaN: a row with no flange pose).
    """
    table = shard.table(["split", *columns])
    train = np.array(table.column("split").to_pylist()) == "train"
    fit = _matrix(table, columns)[train if train.any() else slice(None)]
    if not np.all(np.isfinite(fit)):
        bad = [c for c, ok in zip(columns, np.all(np.isfinite(fit), axis=0), strict=True) if not ok]
        raise DatasetError(f"{shard.path}: training rows without a value in {', '.join(bad)} (no flange pose?)")
    if not len(fit):
        return np.zeros(len(columns), np.float32), np.ones(len(columns), np.float32)
    return fit.mean(axis=0).astype(np.float32), np.maximum(fit.std(axis=0), 1e-6).astype(np.float32)


class SensorRows:
    """The opted-in part of a split's rows: states and gripper actions, physical and normalised.

    Args:
        shard: the shard.
        table: the split's rows (as `split_rows` gives them, holding the state and gripper columns).
        columns: what to load (`sensor_columns`).
    """

    def __init__(self, shard: Shard, table: pa.Table, columns: SensorColumns) -> None:
        self.columns = columns
        self.states = _matrix(table, columns.state).astype(np.float32)  # physical units [m, N, N m]
        self.state_mean, self.state_std = train_stats(shard, columns.state)
        self.normalised_states = ((self.states - self.state_mean) / self.state_std).astype(np.float32)
        grip = (columns.gripper,) if columns.gripper else ()
        self.grippers = _matrix(table, grip).astype(np.float32)  # in [0, 1]
        self.gripper_mean, self.gripper_std = train_stats(shard, grip)
        self.normalised_grippers = ((self.grippers - self.gripper_mean) / self.gripper_std).astype(np.float32)

    def actions(self, twist_targets: F32, indices: npt.NDArray[np.int64]) -> F32:
        """The rows' normalised actions: their normalised twists, then the normalised gripper where there is one."""
        if not self.columns.gripper:
            return twist_targets
        return np.concatenate([twist_targets, self.normalised_grippers[indices]], axis=1)


def refuse_views(rotate90: bool, mirror: bool, down: bool) -> None:
    """The quarter turns, mirror and down vectors are the wrist camera's alone: refused with other cameras or the
    state (their labels would not follow)."""
    used = [name for name, on in (("rotate90", rotate90), ("mirror", mirror), ("down", down)) if on]
    if used:
        raise DatasetError(f"{', '.join(used)} turn the wrist camera's view and twist only: not with cameras or state")


def decode_cameras(
    decode: Any, buffers: list[tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]], index: int, dst: Any
) -> None:
    """Decodes row `index` of each camera's buffer into dst[k] (K x S x S x 3) with `decode(jpeg, dst_k)`."""
    for k, (offsets, blob) in enumerate(buffers):
        decode(blob[offsets[index] : offsets[index + 1]], dst[k])
