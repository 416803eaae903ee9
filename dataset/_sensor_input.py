"""A slice input's sensors beyond the wrist camera: its other cameras' frames, the wrist wrench and the gripper,
each a series of samples at their own stamps (docs/format.md, "Sensors beyond the wrist camera").

The types the readers fill and the slicer's sensor columns take (`_sensor_columns`). The LeRobot reader fills
them from a dataset's camera features, state and action (dataset/lerobot/_import_sensors.py); a session's
reader (the dataset engineer's, in parallel for #44) from its topics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]


@dataclass
class SensorSeries:
    """A sampled signal: stamps [ns] sorted, values (N, D) float64 in the topic's columns' units."""

    stamps: I64
    values: F64


@dataclass
class CameraInput:
    """One camera other than the wrist camera: its frames that are whole JPEGs, in stamp order.

    Attributes:
        name: the camera's name (`/camera/NAME/image/compressed`; `image_NAME` in a shard).
        stamps: capture stamps [ns].
        images: the JPEG bytes.
        spec: its `cameras` metadata entry (docs/format.md), {} where the input has none.
    """

    name: str
    stamps: I64
    images: Sequence[bytes | None]
    spec: dict[str, Any] = field(default_factory=dict)


@dataclass
class SensorInput:
    """What an input has beyond the wrist camera, the twist and the pose; each part None (or {}) where it has none.

    Attributes:
        cameras: the other cameras by name.
        wrench: (fx, fy, fz, tx, ty, tz) samples [N, N m], tool0 frame.
        wrench_spec: the `wrench` metadata entry ({} where the input has none).
        gripper: the gripper command (0 open to 1 closed), (N, 1).
        opening: the gripper opening [m], (N, 1).
    """

    cameras: dict[str, CameraInput] = field(default_factory=dict)
    wrench: SensorSeries | None = None
    wrench_spec: dict[str, Any] = field(default_factory=dict)
    gripper: SensorSeries | None = None
    opening: SensorSeries | None = None

    def names(self) -> tuple[tuple[str, ...], bool, bool, bool]:
        """What it has, to compare inputs: its cameras, whether a wrench, a gripper command, an opening."""
        return tuple(self.cameras), self.wrench is not None, self.gripper is not None, self.opening is not None

    def describe(self) -> str:
        """One phrase for a person: "cameras scene, wrench, gripper command" or "no sensors ..."."""
        cams, wrench, gripper, opening = self.names()
        parts = [f"cameras {', '.join(cams)}"] if cams else []
        parts += [w for w, has in (("wrench", wrench), ("gripper command", gripper), ("gripper state", opening)) if has]
        return ", ".join(parts) or "no sensors beyond the wrist camera"
