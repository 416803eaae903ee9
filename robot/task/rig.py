"""What a task puts on and around the arm beyond the wrist camera (docs/tasks.md): how the world moves
(`physics`), the tool on the flange (`[tool]`), the wrist force/torque sensor (`[wrench]`) and the other cameras
(`[[camera]]`). A task that names none of them is today's: a kinematic world, nothing on the flange but the
camera, one camera; its stored layout and digest leave them out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry import quat_xyzw_from_matrix

PHYSICS = ("kinematic", "dynamic")
TOOL_KINDS = ("probe", "pusher", "gripper")
CAMERA_MOUNTS = ("flange", "world")
# The wrist camera every task has: its name, as `[[camera]]` entries and shard columns call cameras.
WRIST_CAMERA = "wrist"
# The force/torque sensor samples every this many physics steps (500 Hz / 4 = 125 Hz, the least the format
# promises: docs/format.md, "/wrench").
WRENCH_RATES_HZ = (125.0, 250.0, 500.0)
# A camera's largest rate [Hz]: the control loop's (the sim's `SimConfig.rate_hz`, the paper's UR camera setup's
# 30 Hz): the sim takes at most one frame of each camera a tick.
MAX_CAMERA_HZ = 30.0


@dataclass(frozen=True)
class ToolSpec:
    """The tool on the flange (`[tool]`), along the flange's +z, in front of the wrist camera.

    Attributes:
        kind: "probe" (a rod with a ball tip), "pusher" (a rod ending in a flat paddle) or "gripper" (a
            parallel-jaw gripper: two fingers that open and close).
        length: from the flange to the tool's tip (a gripper's fingertips) [m].
        radius: the rod's radius (probe, pusher) or the fingers' half-thickness (gripper) [m].
        width: the pusher's paddle width, or the gripper palm's [m].
        mass: the tool's mass [kg] (the sensor's payload setting compensates it).
        stroke: the gripper's largest opening between the fingers [m].
        grip_force: the gripper's largest squeezing force [N].
        rgba: colour, 4 numbers in [0, 1].
    """

    kind: str
    length: float = 0.12
    radius: float = 0.008
    width: float = 0.06
    mass: float = 0.3
    stroke: float = 0.08
    grip_force: float = 40.0
    rgba: tuple[float, float, float, float] = (0.2, 0.2, 0.22, 1.0)

    @property
    def has_gripper(self) -> bool:
        """True for a parallel-jaw gripper (the action then has a 7th component, `gripper`)."""
        return self.kind == "gripper"

    def to_dict(self) -> dict[str, Any]:
        """The `[tool]` table as plain values."""
        out: dict[str, Any] = {"kind": self.kind, "length": self.length, "radius": self.radius, "mass": self.mass}
        if self.kind != "probe":
            out["width"] = self.width
        if self.kind == "gripper":
            out |= {"stroke": self.stroke, "grip_force": self.grip_force}
        out["rgba"] = list(self.rgba)
        return out


@dataclass(frozen=True)
class WrenchSpec:
    """The wrist force/torque sensor (`[wrench]`), at the tool mount, in the tool frame (`tool0`).

    The sim measures the wrench between the flange and the tool, takes the tool's own weight off (as a UR's
    payload setting does), then adds the sensor's errors: a constant `bias`, a `drift` growing linearly over the
    session, and white `noise`.

    Attributes:
        rate_hz: samples per second (125, 250 or 500: every 4th, 2nd or physics step).
        noise_force: standard deviation of the force noise [N].
        noise_torque: standard deviation of the torque noise [N m].
        bias: a constant offset on (fx, fy, fz, tx, ty, tz) [N, N m].
        drift: offset growth on (fx, fy, fz, tx, ty, tz) per minute [N/min, N m/min].
        range_force: the sensor's range [N]: a reading saturates there (UR e-Series: 50 N).
        range_torque: its torque range [N m] (UR e-Series: 10 N m).
    """

    rate_hz: float = 125.0
    noise_force: float = 0.05
    noise_torque: float = 0.003
    bias: tuple[float, ...] = (0.0,) * 6
    drift: tuple[float, ...] = (0.0,) * 6
    range_force: float = 50.0
    range_torque: float = 10.0

    def to_dict(self) -> dict[str, Any]:
        """The `[wrench]` table as plain values."""
        return {
            "rate_hz": self.rate_hz,
            "noise_force": self.noise_force,
            "noise_torque": self.noise_torque,
            "bias": list(self.bias),
            "drift": list(self.drift),
            "range_force": self.range_force,
            "range_torque": self.range_torque,
        }


@dataclass(frozen=True)
class CameraSpec:
    """A camera other than the wrist camera (`[[camera]]`).

    Attributes:
        name: unique among the task's cameras, not "wrist" (lowercase letters, digits, - or _): its topic is
            `/camera/NAME/image/compressed`.
        mount: "flange" (moves with the arm: `position` and `look_at` in the flange frame) or "world" (fixed:
            in the base frame).
        position: where the camera is [m], in its mount's frame.
        look_at: the point it looks at [m], in the same frame.
        width: image width [px].
        height: image height [px].
        fovy_deg: vertical field of view [deg].
        rate_hz: frames per second; at most the control rate, each frame taken at the first tick it is due.
    """

    name: str
    mount: str
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    width: int = 224
    height: int = 224
    fovy_deg: float = 60.0
    rate_hz: float = 30.0

    def optical_quat_xyzw(self) -> tuple[float, float, float, float]:
        """The camera's optical frame in its mount's frame (x right, y down, z along the view), as (x, y, z, w).

        Up in the image is the mount's +z for a world camera and the flange's -y for a flange camera (as the
        wrist camera's: docs/format.md, frames).
        """
        z = np.subtract(self.look_at, self.position).astype(np.float64)
        z /= np.linalg.norm(z)
        up = np.array([0.0, 0.0, 1.0]) if self.mount == "world" else np.array([0.0, -1.0, 0.0])
        if abs(float(z @ up)) > 0.999:  # looking straight along up: any right-handed choice will do
            up = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(z, up)  # image right; then y = z cross x is image down
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        q = quat_xyzw_from_matrix(np.stack([x, y, z], axis=1))
        return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))

    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) [px] of the pinhole with this size and vertical field of view (square pixels)."""
        f = self.height / 2 / math.tan(math.radians(self.fovy_deg) / 2)
        return (f, f, self.width / 2, self.height / 2)

    def to_dict(self) -> dict[str, Any]:
        """The `[[camera]]` entry as plain values."""
        return {
            "name": self.name,
            "mount": self.mount,
            "position": list(self.position),
            "look_at": list(self.look_at),
            "width": self.width,
            "height": self.height,
            "fovy_deg": self.fovy_deg,
            "rate_hz": self.rate_hz,
        }
