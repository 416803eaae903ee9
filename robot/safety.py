"""The virtual safety workspace: spheres, cylinders and planes, and the safety twist that keeps the arm in.

As in Cosgun et al.: inside the workspace the safety twist is zero; outside it is a twist that drives the
end-effector back inside with a magnitude proportional to the distance to the boundary. Teleop and deployment
both apply ``t_final = t_command + t_safety``.

Composition (documented in docs/architecture.md):
- ``combine = "intersection"`` (default): the allowed region is inside every volume. Each violated volume
  pushes back along its own inward normal with ``gain * distance``; the sum is capped at ``max_linear``.
- ``combine = "union"``: the allowed region is inside any volume. Outside all of them, the nearest volume
  pulls the point back with ``gain * distance``, capped.
- An optional ``[tilt]`` limit bounds the angle between the camera axis and straight down.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .errors import RobotError
from .geometry import matrix_from_quat_xyzw, rotation_between
from .types import FloatArray, Pose, Twist, Wrench, WrenchSample

DOWN = np.array([0.0, 0.0, -1.0])


def _vec3(value: Any, where: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise RobotError(f"{where} must be 3 finite numbers, got {value!r}")
    return arr


def _unit(value: Any, where: str) -> FloatArray:
    arr = _vec3(value, where)
    norm = float(np.linalg.norm(arr))
    if norm < 1e-9:
        raise RobotError(f"{where} must be a non-zero vector, got {value!r}")
    return arr / norm


@dataclass(frozen=True)
class Sphere:
    """Inside a ball: centre [m], radius [m]."""

    center: tuple[float, float, float]
    radius: float

    def sdf(self, p: FloatArray) -> float:
        """Signed distance [m]: negative inside."""
        return float(np.linalg.norm(p - np.asarray(self.center)) - self.radius)

    def outward(self, p: FloatArray) -> FloatArray:
        """Unit direction of increasing distance at p."""
        d = p - np.asarray(self.center)
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Plane:
    """The half-space on the side `normal` points to: a point on the plane [m], the inward normal."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    def sdf(self, p: FloatArray) -> float:
        """Signed distance [m]: negative on the allowed side."""
        return float(-np.dot(p - np.asarray(self.point), np.asarray(self.normal)))

    def outward(self, p: FloatArray) -> FloatArray:
        """Unit direction of increasing distance."""
        return -np.asarray(self.normal, dtype=np.float64)


@dataclass(frozen=True)
class Cylinder:
    """Inside a finite cylinder: centre [m], unit axis, radius [m], half length along the axis [m]."""

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    half_length: float

    def _parts(self, p: FloatArray) -> tuple[FloatArray, float, float, float]:
        axis = np.asarray(self.axis)
        d = p - np.asarray(self.center)
        along = float(np.dot(d, axis))
        radial = d - along * axis
        return radial, along, float(np.linalg.norm(radial)) - self.radius, abs(along) - self.half_length

    def sdf(self, p: FloatArray) -> float:
        """Signed distance [m]: negative inside."""
        _, _, dr, da = self._parts(p)
        if dr <= 0 and da <= 0:
            return max(dr, da)
        return math.hypot(max(dr, 0.0), max(da, 0.0))

    def outward(self, p: FloatArray) -> FloatArray:
        """Unit direction of increasing distance at p (the gradient of `sdf`)."""
        axis = np.asarray(self.axis)
        radial, along, dr, da = self._parts(p)
        rn = float(np.linalg.norm(radial))
        r_dir = radial / rn if rn > 1e-12 else np.zeros(3)
        a_dir = axis * (1.0 if along >= 0 else -1.0)
        if dr <= 0 and da <= 0:
            return r_dir if dr > da else a_dir
        v = max(dr, 0.0) * r_dir + max(da, 0.0) * a_dir
        n = float(np.linalg.norm(v))
        if n > 1e-12:
            return v / n
        # Outside by a rounding error only (on the side wall, 5.6e-17 m): the side it is on, not the axis.
        return r_dir if dr > da and rn > 1e-12 else a_dir


Volume = Sphere | Plane | Cylinder


@dataclass(frozen=True)
class TiltLimit:
    """Bounds the angle between the camera axis (flange +z) and a direction (straight down by default).

    Attributes:
        max_deg: largest allowed tilt [deg].
        gain: angular safety speed per radian beyond the limit [1/s].
        max_angular: cap on the angular safety speed [rad/s].
        axis: the direction the camera axis is held near (unit; a side-view task's view, say).
    """

    max_deg: float = 45.0
    gain: float = 2.0
    max_angular: float = 0.8
    axis: tuple[float, float, float] = (0.0, 0.0, -1.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis", tuple(float(v) for v in _unit(self.axis, "tilt.axis")))


@dataclass(frozen=True)
class ForceLimit:
    """The wrist wrench the arm may feel (`[safety.force]`): above it, the applied twist becomes a retreat.

    Attributes:
        max_force: the largest force magnitude [N].
        max_torque: the largest torque magnitude [N m].
        retreat_speed: the retreat's linear speed along the measured force [m/s].
        retreat_angular: its angular speed along the measured torque, when the torque is over [rad/s].
    """

    max_force: float = 30.0
    max_torque: float = 5.0
    retreat_speed: float = 0.05
    retreat_angular: float = 0.2

    def __post_init__(self) -> None:
        for name in ("max_force", "max_torque", "retreat_speed", "retreat_angular"):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            if not (ok and value > 0):
                raise RobotError(f"safety.force.{name} must be a number > 0, got {value!r}")

    def over(self, wrench: Wrench) -> float:
        """How far over the limit a wrench is: the larger of |f| / max_force and |t| / max_torque (> 1: over)."""
        return max(
            float(np.linalg.norm(wrench.force)) / self.max_force,
            float(np.linalg.norm(wrench.torque)) / self.max_torque,
        )

    def retreat(self, samples: Sequence[WrenchSample]) -> Twist | None:
        """The retreat for the sensor's samples since the last tick, in the tool frame: None while every
        sample is within the limit; else a twist along the force (and the torque, where it is over) of the
        sample furthest over. The wrench is what the world exerts on the tool, so moving along it backs off."""
        if not samples:
            return None
        w = np.array([s.wrench for s in samples], dtype=np.float64).reshape(-1, 6)
        over = np.maximum(
            np.linalg.norm(w[:, :3], axis=1) / self.max_force, np.linalg.norm(w[:, 3:], axis=1) / self.max_torque
        )
        over = np.where(np.isfinite(over), over, -1.0)  # a sample that is not a number backs nothing off
        k = int(np.argmax(over))
        if over[k] <= 1.0:
            return None
        worst = samples[k].wrench
        f, t = worst.force, worst.torque
        lin = f / max(float(np.linalg.norm(f)), 1e-12) * self.retreat_speed
        ang = np.zeros(3)
        if float(np.linalg.norm(t)) > self.max_torque:
            ang = t / float(np.linalg.norm(t)) * self.retreat_angular
        return Twist.from_array(np.concatenate([lin, ang]))

    def to_dict(self) -> dict[str, Any]:
        """The `[safety.force]` table as plain values."""
        return asdict(self)

    @classmethod
    def from_dict(cls, raw: Any) -> ForceLimit:
        """The `[safety.force]` table (each absent key its default).

        Raises:
            RobotError: not a table, an unknown key, or a value not a number > 0.
        """
        known = sorted(cls.__dataclass_fields__)
        if not isinstance(raw, dict):
            raise RobotError(f"safety.force must be a table with the keys {', '.join(known)}, got {raw!r}")
        unknown = sorted(set(raw) - set(known))
        if unknown:
            raise RobotError(f"unknown safety.force keys {unknown}; valid: {known}")
        return cls(**raw)


@dataclass(frozen=True)
class Workspace:
    """A virtual workspace and its safety-twist law.

    Attributes:
        volumes: the spheres, cylinders and planes.
        combine: "intersection" (inside all) or "union" (inside any).
        gain: linear safety speed per metre outside [1/s].
        max_linear: cap on the linear safety speed [m/s].
        tilt: optional bound on the camera axis' tilt from straight down.
        force: optional bound on the wrist wrench (a robot with a force/torque sensor): the recorder's loop
            applies `force.retreat` instead of the command while the sensor reads over it.
    """

    volumes: tuple[Volume, ...]
    combine: Literal["intersection", "union"] = "intersection"
    gain: float = 2.0
    max_linear: float = 0.25
    tilt: TiltLimit | None = field(default=None)
    force: ForceLimit | None = field(default=None)

    def __post_init__(self) -> None:
        if self.combine not in ("intersection", "union"):
            raise RobotError(f"workspace combine must be 'intersection' or 'union', got {self.combine!r}")
        if not self.volumes:
            raise RobotError("workspace needs at least one sphere, cylinder or plane")
        if not (self.gain > 0 and self.max_linear > 0):
            raise RobotError(f"workspace gain and max_linear must be > 0, got {self.gain}, {self.max_linear}")
        if self.tilt is not None and not (0 < self.tilt.max_deg < 180 and self.tilt.gain > 0):
            raise RobotError(f"workspace tilt needs 0 < max_deg < 180 and gain > 0, got {self.tilt}")

    def distance(self, position: FloatArray) -> float:
        """Signed distance [m] from the boundary: <= 0 inside, > 0 outside (a lower bound at corners)."""
        d = [v.sdf(np.asarray(position, dtype=np.float64)) for v in self.volumes]
        return max(d) if self.combine == "intersection" else min(d)

    def contains(self, position: FloatArray) -> bool:
        """True when the point [m] is inside the allowed region (boundary included)."""
        return self.distance(position) <= 0.0

    def linear_correction(self, position: FloatArray) -> FloatArray:
        """Safety velocity [m/s] in the base frame for a point: zero inside, back inside outside."""
        p = np.asarray(position, dtype=np.float64)
        if self.combine == "intersection":
            v = np.zeros(3)
            for vol in self.volumes:
                d = vol.sdf(p)
                if d > 0:
                    v -= self.gain * d * vol.outward(p)
        else:
            dists = [vol.sdf(p) for vol in self.volumes]
            k = int(np.argmin(dists))
            v = -self.gain * dists[k] * self.volumes[k].outward(p) if dists[k] > 0 else np.zeros(3)
        speed = float(np.linalg.norm(v))
        return v * (self.max_linear / speed) if speed > self.max_linear else v

    def angular_correction(self, rot: FloatArray) -> FloatArray:
        """Safety angular velocity [rad/s] in the base frame for a flange rotation (zero within the tilt)."""
        if self.tilt is None:
            return np.zeros(3)
        rotvec = rotation_between(rot[:, 2], np.asarray(self.tilt.axis))
        excess = float(np.linalg.norm(rotvec)) - math.radians(self.tilt.max_deg)
        if excess <= 0:
            return np.zeros(3)
        speed = min(self.tilt.gain * excess, self.tilt.max_angular)
        return rotvec / np.linalg.norm(rotvec) * speed

    def safety_twist(self, pose: Pose) -> Twist:
        """The safety twist for an end-effector pose, in the end-effector frame.

        Args:
            pose: flange pose in the base frame.

        Returns:
            Zero inside the workspace; otherwise a twist back inside, proportional to the distance, capped.
        """
        rot = matrix_from_quat_xyzw(pose.quat_xyzw)
        lin = rot.T @ self.linear_correction(pose.position)
        ang = rot.T @ self.angular_correction(rot)
        return Twist.from_array(np.concatenate([lin, ang]))

    def to_dict(self) -> dict[str, Any]:
        """The workspace in its TOML layout, as plain values (stored in every recording's metadata)."""
        out: dict[str, Any] = {"combine": self.combine, "gain": self.gain, "max_linear": self.max_linear}
        for kind, cls in (("sphere", Sphere), ("cylinder", Cylinder), ("plane", Plane)):
            items = [asdict(v) for v in self.volumes if isinstance(v, cls)]
            if items:
                out[kind] = [{k: list(x) if isinstance(x, tuple) else x for k, x in i.items()} for i in items]
        if self.tilt is not None:
            out["tilt"] = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.tilt).items()}
            if self.tilt.axis == TiltLimit().axis:
                del out["tilt"]["axis"]  # straight down: the layout sessions had before tilt axes
        if self.force is not None:  # left out when absent: the layout sessions had before force limits
            out["force"] = self.force.to_dict()
        return out

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> Workspace:
        """Builds a workspace from the TOML layout (see `default_workspace.toml`)."""
        known = {"combine", "gain", "max_linear", "sphere", "cylinder", "plane", "tilt", "force"}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise RobotError(f"unknown workspace keys {unknown}; valid: {sorted(known)}")
        volumes: list[Volume] = []
        try:
            for i, s in enumerate(raw.get("sphere", [])):
                volumes.append(Sphere(tuple(_vec3(s["center"], f"sphere[{i}].center")), float(s["radius"])))
            for i, c in enumerate(raw.get("cylinder", [])):
                volumes.append(
                    Cylinder(
                        tuple(_vec3(c["center"], f"cylinder[{i}].center")),
                        tuple(_unit(c.get("axis", [0, 0, 1]), f"cylinder[{i}].axis")),
                        float(c["radius"]),
                        float(c["half_length"]),
                    )
                )
            for i, p in enumerate(raw.get("plane", [])):
                volumes.append(
                    Plane(
                        tuple(_vec3(p["point"], f"plane[{i}].point")),
                        tuple(_unit(p["normal"], f"plane[{i}].normal")),
                    )
                )
            tilt = TiltLimit(**raw["tilt"]) if "tilt" in raw else None
            force = ForceLimit.from_dict(raw["force"]) if "force" in raw else None
        except KeyError as err:
            raise RobotError(f"workspace volume is missing the key {err}") from None
        except TypeError as err:
            raise RobotError(f"bad workspace entry: {err}") from None
        for v in volumes:
            size = getattr(v, "radius", 1.0), getattr(v, "half_length", 1.0)
            if min(size) <= 0:
                raise RobotError(f"workspace volume sizes must be > 0: {v}")
        return cls(
            volumes=tuple(volumes),
            combine=raw.get("combine", "intersection"),
            gain=float(raw.get("gain", 2.0)),
            max_linear=float(raw.get("max_linear", 0.25)),
            tilt=tilt,
            force=force,
        )


def load_workspace(path: str | Path | None = None) -> Workspace:
    """Reads a workspace TOML file; None gives the default for the cup scene.

    Raises:
        RobotError: the file is missing, not TOML, or not a valid workspace.
    """
    try:
        if path is None:
            text = resources.files(__package__).joinpath("default_workspace.toml").read_text()
            where = "default workspace"
        else:
            text, where = Path(path).read_text(), str(path)
        raw = tomllib.loads(text)
    except FileNotFoundError:
        raise RobotError(f"workspace file not found: {path}") from None
    except tomllib.TOMLDecodeError as err:
        raise RobotError(f"{where} is not valid TOML: {err}") from None
    try:
        return Workspace.from_dict(raw)
    except RobotError as err:
        raise RobotError(f"{where}: {err}") from None
