"""The manifest's entries that describe a shard's inputs, columns and split (docs/dataset.md, "manifest.json")."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pyarrow as pa

from ._inputs import InputData
from ._sensor_columns import ShardSensors, sensors_entry
from ._table import ShardRows
from ._write import TWIST_COLUMNS, twist_stats
from .config import SliceConfig


def source_entry(d: InputData, used: np.ndarray) -> dict[str, Any]:
    """The manifest's `sources` entry of an input whose images `used` (indices) the shard holds."""
    stamps = d.image_stamps[used]
    return {
        "path": str(d.path),
        "kind": d.kind,
        "sha256": d.sha256,
        "session_id": d.session_id,
        "topics": {
            "image": d.image_topic,
            "twist": d.twist_topic,
            "pose": d.pose_topic,
            "button": d.button_topic,
        },
        "start_ns": d.start_ns,
        "end_ns": d.end_ns,
        "used_range_ns": [int(stamps.min()), int(stamps.max())] if len(stamps) else None,
        "frames_used": len(stamps),
        "edits": edits_entry(d),
    }


def edits_entry(d: InputData) -> dict[str, Any] | None:
    """The demo edits applied to an input, whole (so the shard can be rebuilt from the sessions and these)."""
    if d.edits is None or d.edits.path is None:
        return None
    return {
        "sidecar": str(d.edits.path),
        "sha256": hashlib.sha256(d.edits.path.read_bytes()).hexdigest(),
        **d.edits.state().to_dict(),
        "log": [e.to_dict() for e in d.edits.edits],
    }


def twist_entry(table: pa.Table) -> dict[str, Any]:
    """The manifest's `twist`: its columns, frame, units and training-split stats."""
    mean, std = twist_stats(table)
    return {
        "columns": list(TWIST_COLUMNS),
        "frame": "end-effector",
        "units": "m/s, rad/s",
        "mean": mean.tolist(),
        "std": std.tolist(),
        "computed_over": "train",
    }


def split_entry(config: SliceConfig, keys: list[tuple[str, int]], val: set[tuple[str, int]]) -> dict[str, Any]:
    """The manifest's `split`: how it was drawn and which demos went where."""
    return {
        "seed": config.seed,
        "val_fraction": config.val_fraction,
        "train_demos": [list(k) for k in keys if k not in val],
        "val_demos": [list(k) for k in sorted(val)],
    }


def sensors_summary(
    rows: ShardRows, sensors: ShardSensors, inputs: list[InputData], train: np.ndarray
) -> dict[str, Any]:
    """The manifest's `sensors`: the cameras (sizes from their first frame where the metadata lacks them), the
    wrench with its training-split stats, the gripper."""
    fit = train if train.any() else np.ones(len(train), dtype=bool)  # as the twist's: all rows when none train
    wrench = rows.wrench(fit) if sensors.wrench else np.zeros((0, 6))
    sizes = {c: image_size(rows.image(f"image_{c}", 0)) if rows.num_rows else {} for c in sensors.cameras}
    return sensors_entry(sensors, inputs, wrench, sizes)


def image_size(jpeg: bytes | None) -> dict[str, int | None]:
    """The manifest's `image` size of a JPEG ({"width", "height"} [px], None where it does not decode)."""
    if jpeg is None:
        return {"width": None, "height": None}
    import cv2

    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    return (
        {"width": int(image.shape[1]), "height": int(image.shape[0])}
        if image is not None
        else {"width": None, "height": None}
    )
