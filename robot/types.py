"""Value types shared by every room: twists, poses, joint states, observations.

Conventions (documented once, used everywhere):
- Timestamps are int nanoseconds on the *session clock* (see docs/format.md).
- A twist is (vx, vy, vz, wx, wy, wz) in [m/s] and [rad/s], in the end-effector frame unless a name says
  otherwise.
- Quaternions are (x, y, z, w), as in ROS and Rerun. MuJoCo's (w, x, y, z) never leaves robot/.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class Twist(NamedTuple):
    """A 6-D twist: linear [m/s] then angular [rad/s], in the end-effector frame unless said."""

    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    wx: float = 0.0
    wy: float = 0.0
    wz: float = 0.0

    @classmethod
    def from_array(cls, values: npt.ArrayLike) -> Twist:
        """Builds a twist from any 6-element sequence."""
        a = np.asarray(values, dtype=np.float64).reshape(6)
        return cls(*(float(x) for x in a))

    def as_array(self) -> FloatArray:
        """The twist as a float64 array of 6."""
        return np.array(self, dtype=np.float64)

    @property
    def linear(self) -> FloatArray:
        """(vx, vy, vz) in [m/s]."""
        return np.array(self[:3], dtype=np.float64)

    @property
    def angular(self) -> FloatArray:
        """(wx, wy, wz) in [rad/s]."""
        return np.array(self[3:], dtype=np.float64)

    def is_finite(self) -> bool:
        """True when every component is a finite number."""
        return bool(np.all(np.isfinite(self)))

    def __add__(self, other: object) -> Twist:
        # NamedTuple's + would concatenate; twists add component-wise.
        if not isinstance(other, Twist):
            return NotImplemented
        return Twist(*(a + b for a, b in zip(self, other, strict=True)))


ZERO_TWIST = Twist()
# The axis names, in order: what mappings, shard columns, plots and reports call the six components.
TWIST_AXES: tuple[str, ...] = Twist._fields


def _clamp_norm(v: FloatArray, limit: float) -> FloatArray:
    """v scaled down to norm `limit` if longer; the norm is taken without overflow for huge finite v."""
    big = float(np.abs(v).max())
    if big == 0.0:
        return v
    norm = big * float(np.linalg.norm(v / big))
    return v if norm <= limit else v * (limit / norm)


def clamp_twist(twist: Twist, max_linear: float, max_angular: float) -> Twist:
    """The twist with its linear and angular parts scaled down to the speed limits [m/s], [rad/s] (direction
    kept); a non-finite twist becomes zero. Every backend clamps its commands with this."""
    if not twist.is_finite():
        return Twist()
    lin = _clamp_norm(twist.linear, max_linear)
    ang = _clamp_norm(twist.angular, max_angular)
    return Twist.from_array(np.concatenate([lin, ang]))


class Pose(NamedTuple):
    """A rigid pose: position [m] and orientation as a unit quaternion (x, y, z, w), in a named frame."""

    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float

    @property
    def position(self) -> FloatArray:
        """(x, y, z) in [m]."""
        return np.array(self[:3], dtype=np.float64)

    @property
    def quat_xyzw(self) -> FloatArray:
        """The orientation as (x, y, z, w)."""
        return np.array(self[3:], dtype=np.float64)

    @property
    def down(self) -> FloatArray:
        """Which way is down in this pose's frame (`down_in_flange`): for the flange pose, the camera's tilt."""
        return down_in_flange(self.quat_xyzw)[0]


@dataclass(frozen=True)
class JointState:
    """Joint positions [rad] and velocities [rad/s], in the order of `names`."""

    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]


class Wrench(NamedTuple):
    """A 6-D wrench: force [N] then torque [N m], in a named frame (the wrist sensor's: `tool0`, the tool mount).

    The wrench the world exerts on the tool (docs/format.md, "/wrench"): a tool pressed down onto the table with
    the flange looking down reads a negative fz (the table pushes back along the flange's -z).
    """

    fx: float = 0.0
    fy: float = 0.0
    fz: float = 0.0
    tx: float = 0.0
    ty: float = 0.0
    tz: float = 0.0

    def as_array(self) -> FloatArray:
        """The wrench as a float64 array of 6."""
        return np.array(self, dtype=np.float64)

    @property
    def force(self) -> FloatArray:
        """(fx, fy, fz) [N]."""
        return np.array(self[:3], dtype=np.float64)

    @property
    def torque(self) -> FloatArray:
        """(tx, ty, tz) [N m]."""
        return np.array(self[3:], dtype=np.float64)


# The wrench's component names, in order: its shard columns, plots and LeRobot state names.
WRENCH_AXES: tuple[str, ...] = Wrench._fields


class WrenchSample(NamedTuple):
    """One force/torque sensor sample: its sample time on the session clock [ns] and the wrench (tool frame)."""

    stamp_ns: int
    wrench: Wrench


@dataclass(frozen=True)
class CameraFrame:
    """One frame of a camera other than the wrist camera.

    Attributes:
        stamp_ns: capture time on the session clock [ns].
        image: HxWx3 uint8 RGB.
        jpeg: the frame as the camera sent it when it gives JPEG (recorded as these bytes), else None.
    """

    stamp_ns: int
    image: npt.NDArray[np.uint8]
    jpeg: bytes | None = None


@dataclass(frozen=True)
class Observation:
    """What the robot reports at one control tick.

    Attributes:
        stamp_ns: capture time on the session clock [ns].
        image: the eye-in-hand camera frame, HxWx3 uint8 RGB.
        ee_pose: end-effector (camera flange) pose in the robot base frame.
        joints: joint positions and velocities.
        jpeg: the frame as the camera sent it, when the camera already gives JPEG: recorded as these bytes
            instead of re-encoding `image` (None: the recorder encodes `image`).
        wrench: the wrist force/torque sensor's samples since the previous observation, oldest first (tool
            frame, the tool's own weight compensated); () on a robot without the sensor.
        cameras: the newest frame of each camera other than the wrist camera, by camera name ({} for none);
            a frame whose stamp has not changed since the last tick is not new.
        gripper: the gripper's measured opening [m], None without a gripper.
    """

    stamp_ns: int
    image: npt.NDArray[np.uint8]
    ee_pose: Pose
    joints: JointState
    jpeg: bytes | None = None
    wrench: tuple[WrenchSample, ...] = ()
    cameras: Mapping[str, CameraFrame] = field(default_factory=dict)
    gripper: float | None = None

    @property
    def latest_wrench(self) -> Wrench | None:
        """The newest wrench sample's wrench, None where this observation has none."""
        return self.wrench[-1].wrench if self.wrench else None


def down_in_flange(quats_xyzw: npt.ArrayLike) -> FloatArray:
    """Which way is down in the frame of each orientation: N x 3 unit vectors from N x 4 quaternions (x, y, z,
    w; the frame's rotation in the arm's base frame, as a flange pose and a shard's pose_q* columns hold it).

    Down is the base frame's -z: gravity, for an arm standing on a table (the UR's base frame). In the flange
    frame it says the camera's tilt, which an image shows only through perspective.
    """
    q = np.asarray(quats_xyzw, dtype=np.float64).reshape(-1, 4)
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    # R^T (0, 0, -1): minus the third row of the rotation base <- frame
    return -np.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)], axis=1)
