"""Reading and validating what a task puts on and around the arm (robot/task/rig.py, docs/tasks.md "Physics, a
tool, the wrench sensor and more cameras"): `physics`, `[tool]`, `[wrench]`, `[[camera]]`, `[safety.force]` and
the objects' `mass`, `friction` and `fixed`; one line per bad value, as the rest of the spec (`_check.py`).

The keys each need the world they are meaningful in: `[wrench]` and the objects' physical keys need
`physics = "dynamic"` (a kinematic world has no forces); `[safety.force]` needs a force sensor (`[wrench]`, in a
sim task). A `[tool]` in a sim task needs a dynamic world too (the sim builds the tool there only); a real arm's
task (`sim = false`) may describe its tool whatever `physics` says.
"""

from __future__ import annotations

import math
from typing import Any

from ..config import CAMERA_SIZES_PX, check_camera_size
from ..errors import RobotError
from ._reader import _MISSING, NAME, _Reader
from .rig import (
    CAMERA_MOUNTS,
    MAX_CAMERA_HZ,
    PHYSICS,
    TOOL_KINDS,
    WRENCH_RATES_HZ,
    WRIST_CAMERA,
    CameraSpec,
    ToolSpec,
    WrenchSpec,
)

DYNAMIC_ONLY = 'needs physics = "dynamic" (a kinematic world has no masses, friction or contact forces)'
TOOL_KEYS = set(ToolSpec.__dataclass_fields__)
_WIDTH_KINDS = ("pusher", "gripper")  # the tools with a width: a pusher's paddle, a gripper's palm
# (lo, hi, unit) of each `[safety.force]` value (`safety.ForceLimit`'s fields); each is > 0.
_FORCE_RANGES = {
    "max_force": (0.0, 2000.0, " N"),
    "max_torque": (0.0, 200.0, " N m"),
    "retreat_speed": (0.0, 0.5, " m/s"),
    "retreat_angular": (0.0, 2.0, " rad/s"),
}


def read_physics(r: _Reader) -> Any:
    """The top-level `physics`: "kinematic" (the default) or "dynamic"; None when bad."""
    return r.choice("physics", PHYSICS[0], PHYSICS)


def read_tool(raw: Any, where: str, errors: list[str], physics: Any = "dynamic", sim: Any = True) -> ToolSpec | None:
    """`[tool]`, or None without one (or with a bad value, reported). In a sim task it needs a dynamic world
    (the sim builds the tool only there); a real arm's task (`sim = false`) may describe its tool anyway."""
    if raw is None:
        return None
    n0 = len(errors)
    r = _Reader(where, errors, raw, "tool.", TOOL_KEYS)
    if r.absent:
        return None
    if physics == "kinematic" and sim:
        r.bad("", _MISSING, DYNAMIC_ONLY)
    d = ToolSpec("probe")
    kind = r.choice("kind", _MISSING, TOOL_KINDS)
    values: dict[str, Any] = {
        "kind": kind,
        "length": r.number("length", d.length, 0.02, 0.4, " m (flange to tip)"),
        "radius": r.number("radius", d.radius, 0.002, 0.05, " m"),
        "mass": r.number("mass", d.mass, 0.0, 5.0, " kg (the UR5e's payload is 5 kg)", open_lo=True),
        "rgba": r.numbers("rgba", list(d.rgba), 4, 0.0, 1.0),
    }
    if kind in _WIDTH_KINDS:
        values["width"] = r.number("width", d.width, 0.01, 0.2, " m")
    elif kind is not None and "width" in r.table:
        r.bad("width", r.table["width"], f'is only for a pusher or a gripper (tool.kind = "{kind}" has none)')
    for key, lo, hi, unit in (("stroke", 0.005, 0.2, " m"), ("grip_force", 1.0, 250.0, " N")):
        if kind == "gripper":
            values[key] = r.number(key, getattr(d, key), lo, hi, unit)
        elif kind is not None and key in r.table:
            r.bad(key, r.table[key], f'is only for a gripper (tool.kind = "{kind}" has none)')
    return None if len(errors) > n0 else ToolSpec(**values)


def read_wrench(raw: Any, where: str, errors: list[str], physics: Any) -> WrenchSpec | None:
    """`[wrench]`, the simulated wrist force/torque sensor, or None without one (or with a bad value)."""
    if raw is None:
        return None
    n0 = len(errors)
    r = _Reader(where, errors, raw, "wrench.", set(WrenchSpec.__dataclass_fields__))
    if r.absent:
        return None
    if physics == "kinematic":
        r.bad("", _MISSING, DYNAMIC_ONLY)
    d = WrenchSpec()
    values: dict[str, Any] = {
        "rate_hz": r.choice("rate_hz", d.rate_hz, WRENCH_RATES_HZ, " Hz (every 4th, 2nd or 500 Hz physics step)"),
        "noise_force": r.number("noise_force", d.noise_force, 0.0, 10.0, " N (standard deviation)"),
        "noise_torque": r.number("noise_torque", d.noise_torque, 0.0, 1.0, " N m (standard deviation)"),
        "range_force": r.number("range_force", d.range_force, 0.0, 5000.0, " N", open_lo=True),
        "range_torque": r.number("range_torque", d.range_torque, 0.0, 500.0, " N m", open_lo=True),
    }
    for key, per in (("bias", ""), ("drift", " per minute")):
        values[key] = r.numbers(
            key, list(getattr(d, key)), 6, -5000.0, 5000.0, f" (fx, fy, fz [N], tx, ty, tz [N m]){per}"
        )
        f_range, t_range = values["range_force"], values["range_torque"]
        six = values[key]
        if six is None or f_range is None or t_range is None:
            continue
        if max(map(abs, six[:3])) >= f_range or max(map(abs, six[3:])) >= t_range:
            rule = (
                f"must be within the sensor's range{per}: each force component below wrench.range_force = "
                f"{f_range:g} N, each torque below wrench.range_torque = {t_range:g} N m"
            )
            r.bad(key, list(six), rule)
    return None if len(errors) > n0 else WrenchSpec(**values)


def read_cameras(r: _Reader) -> tuple[CameraSpec, ...] | None:
    """The `[[camera]]` list (the cameras beyond the wrist camera), () without one, None with a bad value."""
    n0 = len(r.errors)
    cameras: list[CameraSpec] = []
    first: dict[str, int] = {}
    for i, raw in enumerate(r.tables("camera", required=False)):
        c = _Reader(r.where, r.errors, raw, f"camera[{i}].", set(CameraSpec.__dataclass_fields__))
        name = c.text("name", pattern=NAME)
        if name == WRIST_CAMERA:
            c.bad(
                "name",
                name,
                f'is the wrist camera\'s, which every task has ("{WRIST_CAMERA}"): name this one otherwise',
            )
        elif name in first:
            c.bad("name", name, f"must be unique among the cameras; camera[{first[name]}] has it")
        if name is not None:
            first.setdefault(name, i)
        d = CameraSpec("x", "world", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        values = {
            "name": name,
            "mount": c.choice("mount", _MISSING, CAMERA_MOUNTS),
            "position": c.numbers("position", _MISSING, 3, -3.0, 3.0, " m, in the mount's frame"),
            "look_at": c.numbers("look_at", _MISSING, 3, -3.0, 3.0, " m, in the mount's frame"),
            "width": _size(c, "width", d.width),
            "height": _size(c, "height", d.height),
            "fovy_deg": c.number("fovy_deg", d.fovy_deg, 1.0, 170.0, " deg"),
            "rate_hz": c.number(
                "rate_hz", d.rate_hz, 0.0, MAX_CAMERA_HZ, " Hz (at most the control rate: one frame a tick)", True
            ),
        }
        at, to = values["position"], values["look_at"]
        if at is not None and to is not None and math.dist(at, to) < 1e-3:
            c.bad("look_at", list(to), f"must differ from camera[{i}].position (the camera looks from it to here)")
        if len(r.errors) == n0:
            cameras.append(CameraSpec(**values))
    return None if len(r.errors) > n0 else tuple(cameras)


def _size(c: _Reader, key: str, default: int) -> Any:
    """A camera image side [px], by the rule of every setting that sizes a sim camera (`check_camera_size`)."""
    value = c.integer(key, default, *CAMERA_SIZES_PX, " px")
    if value is not None:
        try:
            check_camera_size(c.prefix + key, value)
        except RobotError as err:
            c.bad(key, value, str(err))
            return None
    return value


def check_force(s: _Reader) -> None:
    """`[safety.force]`'s values, key by key (in the `[safety]` table `s`); each absent one is ForceLimit's."""
    from ..safety import ForceLimit

    d = ForceLimit()
    f = _Reader(s.where, s.errors, s.table["force"], "safety.force.", set(_FORCE_RANGES))
    for key, (lo, hi, unit) in _FORCE_RANGES.items():
        f.number(key, getattr(d, key), lo, hi, unit, open_lo=True)


def check_force_sensor(safety: Any, wrench: WrenchSpec | None, sim: Any, where: str, errors: list[str]) -> None:
    """A force limit needs a sensor that reads it: a sim task's `[wrench]` (a real arm's is its own), with a
    range above the limit (a reading saturates at the range, so a limit at or above it is never passed)."""
    force = (safety or {}).get("force")
    if not isinstance(force, dict):
        return
    if wrench is None:
        if sim:
            errors.append(f"{where}: safety.force: needs a wrist force/torque sensor to read it: a [wrench] table")
        return
    for key, range_key, unit in (("max_force", "range_force", "N"), ("max_torque", "range_torque", "N m")):
        limit, top = force.get(key), getattr(wrench, range_key)
        if limit is not None and limit >= top:
            errors.append(
                f"{where}: safety.force.{key} = {limit!r}: must be below wrench.{range_key} = {top:g} {unit} "
                "(the sensor saturates there, so the limit would never be passed)"
            )


def read_object_physics(r: _Reader, physics: Any) -> tuple[Any, Any, Any]:
    """An object's (mass [kg] or None, friction or None, fixed); each key given needs a dynamic world."""
    mass = r.number("mass", None, 0.0, 100.0, " kg", open_lo=True)
    friction = r.number("friction", None, 0.0, 5.0, " (sliding friction coefficient)")
    fixed = r.flag("fixed", False)
    if physics == "kinematic":
        for key in ("mass", "friction", "fixed"):
            if key in r.table:
                r.bad(key, r.table[key], DYNAMIC_ONLY)
    return mass, friction, fixed
