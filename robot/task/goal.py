"""The goal test of a task, "the camera at this pose relative to the target": shared by teacher and deploy.

A goal is a camera pose in the target object's frame: the camera looks along `view` at `point`, from
`standoff_m` away (the teacher's aim; anything in [min_standoff_m, max_standoff_m] counts), within
`max_offset_m` of the line of sight, its optical axis within `max_tilt_deg` of `view`, and, where the task
says yaw about the optical axis matters (`yaw_axis`), its x axis within `max_yaw_deg` of that direction.

The paper's cup (the default): look straight down into the cup from 25 cm above its rim.

All arithmetic for a target at yaw 0 with a view along a base axis is exact component selection, so the cup
task measures bit for bit what the original cup-only test measured (tests/robot/test_task_golden.py).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from ..errors import RobotError
from ..geometry import matrix_from_quat_xyzw
from ..types import FloatArray, Pose

Vec3 = tuple[float, float, float]

# The pre-task sessions' "goal" metadata keys (cup only) and what they are now.
_LEGACY_KEYS = {
    "height_m": "standoff_m",
    "min_height_m": "min_standoff_m",
    "max_height_m": "max_standoff_m",
}


def _clean(v: FloatArray) -> FloatArray:
    """`v` with -0.0 made 0.0 (so a product with it never changes a later sum's sign of zero)."""
    return np.where(v == 0.0, 0.0, v)


def _dot(a: FloatArray, b: FloatArray) -> float:
    """A 3-vector dot product in plain float arithmetic (no fused multiply-add: exact for unit axes)."""
    return float(a[0]) * float(b[0]) + float(a[1]) * float(b[1]) + float(a[2]) * float(b[2])


def yaw_matrix(yaw_rad: float) -> FloatArray:
    """Rotation about the base z axis (an object standing on the table turned by `yaw_rad`)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _turn(yaw_rad: float, v: FloatArray) -> FloatArray:
    """`v` (object frame) in the base frame of an object at yaw `yaw_rad` (exactly `v` at yaw 0)."""
    if yaw_rad == 0.0:
        return np.asarray(v, dtype=np.float64)
    return np.asarray(yaw_matrix(yaw_rad) @ np.asarray(v, dtype=np.float64))


class GoalFrame(NamedTuple):
    """The goal's geometry in the base frame for a target at one pose.

    Attributes:
        point: what the camera looks at [m].
        view: the optical axis at the goal (unit).
        u: first unit axis across the view (the goal frame's x).
        v: second unit axis across the view (its y; u, v, up right-handed).
        up: -view, cleaned of negative zeros (the goal frame's z: back towards the camera).
        yaw_ref: the camera x axis at the goal when yaw matters, else None.
    """

    point: FloatArray
    view: FloatArray
    u: FloatArray
    v: FloatArray
    up: FloatArray
    yaw_ref: FloatArray | None


def _across(view: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit axes across `view`: u from base x (or y when the view is along x), v = up x u, turned half
    a turn about the view where that makes v point down the world (so a side view's v is "up")."""
    up = -view
    seed = np.array([1.0, 0.0, 0.0]) if abs(float(view[0])) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = seed - _dot(seed, up) * up
    u = _clean(u / float(np.linalg.norm(u)))
    v = _clean(np.cross(up, u))
    if float(v[2]) < -1e-9:  # a side view: v points up the world, as an image's "up" would
        u, v = _clean(-u), _clean(-v)
    return u, v


@dataclass(frozen=True)
class GoalSpec:
    """Where the goal is and how close counts (the `[goal]` table of a task spec, docs/tasks.md).

    Attributes:
        target: the scene object the goal is relative to.
        point: what the camera looks at, in the target's frame [m] (z up from where it stands).
        view: the camera's optical axis at the goal, in the target's frame (normalised).
        standoff_m: the teacher's distance from `point` along the view [m].
        min_standoff_m: the nearest distance that counts [m].
        max_standoff_m: the farthest distance that counts [m].
        max_offset_m: largest distance of the camera from the line of sight through `point` [m].
        max_tilt_deg: largest angle between the optical axis and `view` [deg].
        yaw_axis: the camera's x axis at the goal, in the target's frame, when the yaw about the optical
            axis matters (None: any yaw counts).
        max_yaw_deg: largest angle between the camera's x axis and `yaw_axis` [deg] (when yaw matters).
        mirror: the target and its goal look the same mirrored across the plane through `point` spanned by
            `view` and `yaw_axis` (a mug with its handle on that axis), or by `view` and `mirror_axis` where
            any yaw counts (a crate's marker, mirrored left to right): an image flipped across the camera's
            x axis, with its twist mirrored, is then a demonstration too, and the trainer may use it (checked
            against the target's shape by the task check). Where yaw is free the flip is the view of the
            same world from a camera turned about its optical axis, which the goal does not mind, so any
            plane of the target's symmetry through the line of sight serves.
        mirror_axis: with `mirror` and no `yaw_axis`, the direction across the view that spans the mirror
            plane with it, in the target's frame (normalised across the view); None otherwise.
        hold_s: how long the goal must hold to count [s].
        time_limit_s: a deploy trial's time limit [s].
    """

    target: str = "cup"
    point: Vec3 = (0.0, 0.0, 0.10)
    view: Vec3 = (0.0, 0.0, -1.0)
    standoff_m: float = 0.25
    min_standoff_m: float = 0.15
    max_standoff_m: float = 0.35
    max_offset_m: float = 0.025
    max_tilt_deg: float = 10.0
    yaw_axis: Vec3 | None = None
    max_yaw_deg: float = 15.0
    mirror: bool = False
    mirror_axis: Vec3 | None = None
    hold_s: float = 0.4
    time_limit_s: float = 60.0

    def __post_init__(self) -> None:
        if not 0 < self.min_standoff_m <= self.standoff_m <= self.max_standoff_m:
            raise RobotError(
                "GoalSpec needs 0 < min_standoff_m <= standoff_m <= max_standoff_m, got "
                f"{self.min_standoff_m}, {self.standoff_m}, {self.max_standoff_m}"
            )
        if self.max_offset_m <= 0 or not 0 < self.max_tilt_deg < 90 or not 0 < self.max_yaw_deg < 180:
            raise RobotError(f"GoalSpec max_offset_m > 0, max_tilt_deg in (0, 90), max_yaw_deg in (0, 180): {self}")
        norm = math.sqrt(sum(c * c for c in self.view))
        if not norm > 1e-9:
            raise RobotError(f"GoalSpec.view must be a non-zero vector, got {self.view}")
        # Normalising is idempotent: a unit vector (a stored task's, normalised when it was first read) is kept
        # bit for bit, as dividing again by its norm may move its last digit and so the task's digest.
        unit = abs(norm - 1.0) <= 1e-12
        object.__setattr__(self, "view", tuple(float(c) / (1.0 if unit else norm) for c in self.view))
        if self.mirror_axis is not None and (self.yaw_axis is not None or not self.mirror):
            raise RobotError("GoalSpec.mirror_axis is for a mirror where yaw is free: set mirror, leave yaw_axis out")
        if self.mirror and self.yaw_axis is None and self.mirror_axis is None:
            raise RobotError(
                "GoalSpec.mirror needs a yaw_axis or a mirror_axis: the mirror plane is spanned by the view and it"
            )
        for name in ("yaw_axis", "mirror_axis"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, self._across_view(name))

    def _across_view(self, name: str) -> Vec3:
        """Field `name` (a direction) made a unit vector across the view; one already so is kept bit for bit."""
        given = np.asarray(getattr(self, name), dtype=np.float64)
        along = _dot(given, np.asarray(self.view))
        ax = given - along * np.asarray(self.view)
        if not float(np.linalg.norm(ax)) > 1e-6:
            raise RobotError(f"GoalSpec.{name} {getattr(self, name)} must not be along the view {self.view}")
        if abs(along) > 1e-12 or abs(float(np.linalg.norm(given)) - 1.0) > 1e-12:
            given = ax / float(np.linalg.norm(ax))  # else already a unit vector across the view
        return (float(given[0]), float(given[1]), float(given[2]))

    @property
    def mirror_normal(self) -> FloatArray | None:
        """The mirror plane's unit normal in the target's frame (it passes through `point`), or None."""
        axis = self.yaw_axis if self.yaw_axis is not None else self.mirror_axis
        if not self.mirror or axis is None:
            return None
        n = np.cross(np.asarray(self.view), np.asarray(axis))
        return np.asarray(n / float(np.linalg.norm(n)))

    @property
    def yaw_matters(self) -> bool:
        """True when the camera's turn about its optical axis is part of the goal."""
        return self.yaw_axis is not None

    def frame(self, target_position: FloatArray, target_yaw: float = 0.0) -> GoalFrame:
        """The goal's point and axes in the base frame for a target standing at `target_position` [m],
        turned by `target_yaw` [rad] about the vertical."""
        pos = np.asarray(target_position, dtype=np.float64)
        point = pos + _turn(target_yaw, np.asarray(self.point))
        view = _turn(target_yaw, np.asarray(self.view))
        u, v = _across(view)
        ref = None if self.yaw_axis is None else _turn(target_yaw, np.asarray(self.yaw_axis))
        return GoalFrame(point, view, u, v, _clean(-view), ref)

    def aim(self, target_position: FloatArray, target_yaw: float = 0.0) -> FloatArray:
        """The teacher's flange position [m] for a target at `target_position` (and yaw [rad])."""
        local = np.asarray(self.point) - self.standoff_m * np.asarray(self.view)
        return np.asarray(target_position, dtype=np.float64) + _turn(target_yaw, local)

    def rotation(self, frame: GoalFrame) -> FloatArray | None:
        """The goal's full flange rotation (columns x, y, z) when yaw matters, else None (only the view)."""
        if frame.yaw_ref is None:
            return None
        z = frame.view
        y = np.cross(z, frame.yaw_ref)
        return np.column_stack([frame.yaw_ref, y / float(np.linalg.norm(y)), z])

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for metadata (tuples as lists); `mirror` and `mirror_axis` only when set, so a goal
        without them keeps the metadata (and the task digest) it had before the fields existed."""
        d = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        if not self.mirror:
            del d["mirror"]
        if self.mirror_axis is None:
            del d["mirror_axis"]
        return d

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> GoalSpec:
        """A goal from `to_dict`'s layout, or from a pre-task session's cup-only "goal" metadata."""
        known = {f for f in cls.__dataclass_fields__}
        values: dict[str, Any] = {}
        for key, value in raw.items():
            key = _LEGACY_KEYS.get(key, key)
            if key in known:
                values[key] = tuple(value) if isinstance(value, list) else value
        return cls(**values)


class GoalError(NamedTuple):
    """How far a pose is from the goal.

    Attributes:
        offset_m: distance from the line of sight [m] (the cup: horizontal distance from its axis).
        height_m: distance from the point along the view [m] (the cup: height above its rim).
        tilt_deg: angle between the optical axis and the view [deg].
        yaw_deg: angle between the camera's x axis and the goal's (0 when yaw does not matter) [deg].
    """

    offset_m: float
    height_m: float
    tilt_deg: float
    yaw_deg: float = 0.0


def goal_error(
    pose: Pose, target_position: FloatArray, goal: GoalSpec | None = None, target_yaw: float = 0.0
) -> GoalError:
    """Measures a flange pose (base frame) against `goal` for a target at `target_position` [m] and yaw [rad]."""
    goal = goal or GoalSpec()
    frame = goal.frame(target_position, target_yaw)
    p = pose.position
    pos = np.asarray(target_position, dtype=np.float64)
    # (p - position) - point, in this order: the cup's original test computed its height so.
    d = (np.asarray(p, dtype=np.float64) - pos) - _turn(target_yaw, np.asarray(goal.point))
    rot = matrix_from_quat_xyzw(pose.quat_xyzw)
    axis = rot[:, 2]
    tilt = math.degrees(math.acos(float(np.clip(_dot(axis, frame.view), -1.0, 1.0))))
    yaw = 0.0
    if frame.yaw_ref is not None:
        x = rot[:, 0]
        yaw = abs(math.degrees(math.atan2(_dot(np.cross(frame.yaw_ref, x), frame.view), _dot(x, frame.yaw_ref))))
    return GoalError(
        offset_m=float(np.hypot(_dot(d, frame.u), _dot(d, frame.v))),
        height_m=-_dot(d, frame.view),
        tilt_deg=tilt,
        yaw_deg=yaw,
    )


def at_goal(pose: Pose, target_position: FloatArray, spec: GoalSpec, target_yaw: float = 0.0) -> bool:
    """True when the camera is at `spec`'s goal within its tolerances."""
    err = goal_error(pose, target_position, spec, target_yaw)
    return (
        err.offset_m <= spec.max_offset_m
        and spec.min_standoff_m <= err.height_m <= spec.max_standoff_m
        and err.tilt_deg <= spec.max_tilt_deg
        and (not spec.yaw_matters or err.yaw_deg <= spec.max_yaw_deg)
    )


def hold_ticks(hold_s: float, rate_hz: float) -> int:
    """How many ticks in a row at the goal hold it for `hold_s` [s] at `rate_hz` [Hz]: the fewest n whose n
    periods, counted as `n * (1 / rate_hz)` in floating point, reach `hold_s` (0 for a hold of 0 s: the first
    tick's test ends it). The teacher's demo and a deploy trial both end on it; at 30 Hz a 0.4 s hold is 12.

    Raises:
        RobotError: a hold below 0 or not finite, or a rate that is not above 0.
    """
    if not (hold_s >= 0 and math.isfinite(hold_s)):
        raise RobotError(f"a goal hold must be >= 0 s, got {hold_s}")
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise RobotError(f"a rate must be > 0 Hz, got {rate_hz}")
    period = 1.0 / rate_hz
    n = math.ceil(hold_s * rate_hz)  # the answer up to the rounding of the two products: fixed below
    while n > 0 and (n - 1) * period >= hold_s:
        n -= 1
    while n * period < hold_s:
        n += 1
    return n
