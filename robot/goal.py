"""The goal test, "the camera is directly above the cup, looking into it": shared by teacher and deploy."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from ._geometry import matrix_from_quat_xyzw
from ._mjcf import CUP_HEIGHT_M
from .errors import RobotError
from .types import FloatArray, Pose


@dataclass(frozen=True)
class GoalSpec:
    """Where "above the cup" is and how close counts.

    Attributes:
        height_m: the teacher's target height of the flange above the cup rim [m].
        max_offset_m: largest horizontal distance from the cup axis [m].
        min_height_m: lowest flange height above the rim [m].
        max_height_m: highest flange height above the rim [m].
        max_tilt_deg: largest angle between the camera axis and straight down [deg].
    """

    height_m: float = 0.25
    max_offset_m: float = 0.025
    min_height_m: float = 0.15
    max_height_m: float = 0.35
    max_tilt_deg: float = 10.0

    def __post_init__(self) -> None:
        if not 0 < self.min_height_m <= self.height_m <= self.max_height_m:
            raise RobotError(
                "GoalSpec needs 0 < min_height_m <= height_m <= max_height_m, got "
                f"{self.min_height_m}, {self.height_m}, {self.max_height_m}"
            )
        if self.max_offset_m <= 0 or not 0 < self.max_tilt_deg < 90:
            raise RobotError(f"GoalSpec max_offset_m must be > 0 and max_tilt_deg in (0, 90): {self}")

    def target(self, cup_position: FloatArray) -> FloatArray:
        """The teacher's target flange position [m] above a cup standing at `cup_position`."""
        return np.asarray(cup_position, dtype=np.float64) + np.array([0.0, 0.0, CUP_HEIGHT_M + self.height_m])

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for metadata."""
        return asdict(self)


class GoalError(NamedTuple):
    """How far a pose is from the goal: horizontal offset [m], height above the rim [m], tilt [deg]."""

    offset_m: float
    height_m: float
    tilt_deg: float


def goal_error(pose: Pose, cup_position: FloatArray) -> GoalError:
    """Measures a flange pose (base frame) against a cup standing at `cup_position` [m]."""
    p = pose.position
    cup = np.asarray(cup_position, dtype=np.float64)
    axis = matrix_from_quat_xyzw(pose.quat_xyzw)[:, 2]
    tilt = math.degrees(math.acos(float(np.clip(-axis[2], -1.0, 1.0))))
    return GoalError(
        offset_m=float(np.hypot(p[0] - cup[0], p[1] - cup[1])),
        height_m=float(p[2] - cup[2] - CUP_HEIGHT_M),
        tilt_deg=tilt,
    )


def at_goal(pose: Pose, cup_position: FloatArray, spec: GoalSpec) -> bool:
    """True when the camera is directly above the cup, looking into it, within `spec`'s tolerances."""
    err = goal_error(pose, cup_position)
    return (
        err.offset_m <= spec.max_offset_m
        and spec.min_height_m <= err.height_m <= spec.max_height_m
        and err.tilt_deg <= spec.max_tilt_deg
    )
