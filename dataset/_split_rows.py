"""One split of a shard as `ShardDataset` holds it: its rows (corrections repeated as weighted), their JPEG
bytes as one flat buffer, which way is down at each row, and each row's gripper label."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from demotape.robot import down_in_flange

from ._sensor_columns import GRIPPER_COLUMN
from ._write import TWIST_COLUMNS
from .errors import DatasetError
from .shard import Shard


def split_rows(shard: Shard, split: str, correction_weight: float, poses: list[str]) -> tuple[pa.Table, int]:
    """The rows of one split (images, twists, origins where stored, the `poses` columns), each correction
    row repeated round(correction_weight) times; and how many of its rows are corrections (before repeats)."""
    origin = ["origin"] if "origin" in shard.table_columns() else []
    table = shard.table(["image", "split", *TWIST_COLUMNS, *origin, *poses])
    if split != "all":
        mask = np.array(table.column("split").to_pylist()) == split
        table = table.filter(mask)
    corrections = int((np.array(table.column("origin").to_pylist()) == "correction").sum()) if origin else 0
    if correction_weight > 1 and corrections:
        correction = np.array(table.column("origin").to_pylist()) == "correction"
        table = table.take(np.repeat(np.arange(table.num_rows), np.where(correction, int(correction_weight), 1)))
    return table, corrections


def jpeg_buffer(table: pa.Table, column: str = "image") -> tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
    """The rows' JPEG bytes (of `column`) as one flat buffer plus offsets (row i is blob[offsets[i]:offsets[i + 1]]):
    items slice it without per-row Python objects, and a worker process receives it as one buffer."""
    images = table.column(column).cast(pa.large_binary()).combine_chunks()
    offsets = np.frombuffer(images.buffers()[1], dtype=np.int64)[images.offset : images.offset + len(images) + 1]
    blob = np.frombuffer(images.buffers()[2], dtype=np.uint8) if len(images) else np.zeros(0, np.uint8)
    return offsets, blob


def down_vectors(shard: Shard, table: pa.Table, poses: list[str], split: str) -> npt.NDArray[np.float32]:
    """Which way is down in the camera's frame at each row, from its flange orientation (the `poses` columns).

    Raises:
        DatasetError: a row has no flange pose.
    """
    quats = np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in poses], axis=1).astype(float)
    missing = int((~np.isfinite(quats).all(axis=1) | (np.abs(quats).sum(axis=1) == 0)).sum())
    if missing:
        raise DatasetError(
            f"{shard.path}: {missing} of {len(quats)} {split} rows have no flange pose, and "
            "which way is down (down_input) comes from it: record with the arm's pose, or train without it"
        )
    return down_in_flange(quats).astype(np.float32)


def gripper_column(shard: Shard, opted_in: bool) -> list[str]:
    """The column a `ShardDataset` with `gripper` reads besides its own: `gripper`.

    Raises:
        DatasetError: `opted_in` (other cameras or the state: their action holds the gripper already), or the
            shard has no gripper column.
    """
    if opted_in:
        raise DatasetError("gripper adds the wrist camera's gripper label: with cameras or state the action has it")
    if GRIPPER_COLUMN not in shard.table_columns():
        raise DatasetError(f"{shard.path} has no {GRIPPER_COLUMN!r} column (a session with a gripper gives one)")
    return [GRIPPER_COLUMN]


def gripper_labels(shard: Shard, table: pa.Table, split: str) -> npt.NDArray[np.float32]:
    """The rows' gripper commands (0 open .. 1 closed), as recorded.

    Raises:
        DatasetError: a row without a finite command.
    """
    values = table.column(GRIPPER_COLUMN).to_numpy(zero_copy_only=False).astype(np.float32)
    missing = int((~np.isfinite(values)).sum())
    if missing:
        raise DatasetError(f"{shard.path}: {missing} of {len(values)} {split} rows have no gripper command")
    return values
