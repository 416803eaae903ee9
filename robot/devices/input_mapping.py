"""Input-device mappings: which axis or button of a gamepad or SpaceMouse drives which twist component.

A mapping is a TOML file (docs/teleop.md; defaults ship as `gamepad.toml` and `spacemouse.toml` beside this
module). Each twist component (vx vy vz wx wy wz, end-effector frame) is driven by an axis, optionally minus a
second axis (the two triggers), or by a pair of buttons; each has a sign, a deadzone and an expo curve. Full
stick is the `[speed]` section's speed times the current speed scale. The buttons: `record` (press toggles
the demo, as the paper's operator did), `deadman` (while released: zero twist; "" for none), `takeover`
(held: the operator drives instead of the policy), `speed_up` / `speed_down` (scale the speeds by `step`),
`discard` (teleop: drop the latest demonstration; it may share a button with `takeover`, which acts only in
deploy --takeover).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotError
from ..types import TWIST_AXES, Twist

COMPONENTS = TWIST_AXES  # a mapping drives the twist axes by name
FUNCTIONS = ("record", "deadman", "takeover", "speed_up", "speed_down", "discard")
# Functions that never act in the same session may share a button: discard in teleop, takeover in deploy.
_SHARED = frozenset({"buttons.takeover", "buttons.discard"})

# SDL GameController names (SDL_GameControllerGetStringForAxis / ...ForButton), and a SpaceMouse's.
GAMEPAD_AXES = ("leftx", "lefty", "rightx", "righty", "lefttrigger", "righttrigger")
GAMEPAD_BUTTONS = (
    "a",
    "b",
    "x",
    "y",
    "back",
    "guide",
    "start",
    "leftstick",
    "rightstick",
    "leftshoulder",
    "rightshoulder",
    "dpup",
    "dpdown",
    "dpleft",
    "dpright",
)
SPACEMOUSE_AXES = ("x", "y", "z", "rx", "ry", "rz")
SPACEMOUSE_BUTTONS = ("left", "right")
DEVICE_NAMES = {"gamepad": (GAMEPAD_AXES, GAMEPAD_BUTTONS), "spacemouse": (SPACEMOUSE_AXES, SPACEMOUSE_BUTTONS)}


@dataclass(frozen=True)
class AxisMap:
    """How one twist component is read from the device.

    Attributes:
        axis: the axis driving it ("" when buttons drive it).
        minus: an axis subtracted from `axis` (e.g. left trigger from right trigger); "" for none.
        buttons: (positive, negative) buttons driving it at full stick; ("", "") for none.
        sign: +1 or -1.
        deadzone: fraction of the axis' range that reads as zero; the live range is rescaled to [0, 1].
        expo: 0 (linear) .. 1 (cubic): fine control near the centre.
    """

    axis: str = ""
    minus: str = ""
    buttons: tuple[str, str] = ("", "")
    sign: float = 1.0
    deadzone: float = 0.1
    expo: float = 0.0


@dataclass(frozen=True)
class Mapping:
    """A device mapping (see the module docstring).

    Attributes:
        device: "gamepad" or "spacemouse".
        components: the six twist components, in COMPONENTS order.
        buttons: function -> button name ("" where unmapped).
        max_linear: full-stick linear speed [m/s] at scale 1.
        max_angular: full-stick angular speed [rad/s] at scale 1.
        scale: the speed scale at the start.
        step: factor one press of speed_up / speed_down applies.
        scale_range: (lowest, highest) speed scale.
        source: the file it came from ("default gamepad mapping" for a shipped one).
    """

    device: str
    components: tuple[AxisMap, ...]
    buttons: dict[str, str]
    max_linear: float = 0.05
    max_angular: float = 0.25
    scale: float = 1.0
    step: float = 1.25
    scale_range: tuple[float, float] = (0.25, 2.0)
    source: str = ""

    def twist(self, axes: dict[str, float], buttons: dict[str, bool], scale: float) -> Twist:
        """The twist the device state asks for at a speed scale."""
        out = np.zeros(6)
        for i, c in enumerate(self.components):
            if c.axis:
                raw = axes.get(c.axis, 0.0) - (axes.get(c.minus, 0.0) if c.minus else 0.0)
                value = shape(raw, c.deadzone, c.expo)
            else:
                pos, neg = c.buttons
                value = float(buttons.get(pos, False)) - float(buttons.get(neg, False))
            out[i] = c.sign * value
        speeds = np.array([self.max_linear] * 3 + [self.max_angular] * 3) * scale
        return Twist.from_array(out * speeds)

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for the session metadata."""
        return {
            "device": self.device,
            "source": self.source,
            "axes": {
                name: {k: v for k, v in vars(c).items() if v not in ("", ("", ""))}
                for name, c in zip(COMPONENTS, self.components, strict=True)
            },
            "buttons": {k: v for k, v in self.buttons.items() if v},
            "speed": {
                "linear": self.max_linear,
                "angular": self.max_angular,
                "scale": self.scale,
                "step": self.step,
                "scale_range": list(self.scale_range),
            },
        }


def shape(value: float, deadzone: float, expo: float) -> float:
    """An axis reading in [-1, 1] through a deadzone (live range rescaled, continuous at its edge) and an
    expo curve: (1 - expo) * x + expo * x**3."""
    x = max(-1.0, min(1.0, float(value)))
    if not math.isfinite(x) or abs(x) <= deadzone:
        return 0.0
    x = math.copysign((abs(x) - deadzone) / (1.0 - deadzone), x)
    return (1.0 - expo) * x + expo * x**3


def load_mapping(device: str, path: str | Path | None = None) -> Mapping:
    """The mapping for a device: a TOML file, or the shipped default for that device when `path` is None.

    Raises:
        RobotError: one line naming the file and the key: an unknown device, axis, button or key, a bad
            number, or two functions on one button.
    """
    if device not in DEVICE_NAMES:
        raise RobotError(f"unknown input device {device!r} (known: {', '.join(DEVICE_NAMES)})")
    try:
        if path is None:
            where = f"default {device} mapping"
            text = resources.files(__package__).joinpath(f"{device}.toml").read_text()
        else:
            where = str(path)
            text = Path(path).read_text()
        raw = tomllib.loads(text)
    except FileNotFoundError:
        raise RobotError(f"mapping file not found: {path}") from None
    except tomllib.TOMLDecodeError as err:
        raise RobotError(f"{where} is not valid TOML: {err}") from None
    return _parse(raw, device, where)


def _fail(where: str, key: str, why: str) -> RobotError:
    return RobotError(f"{where}: {key}: {why}")


def _number(where: str, key: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise _fail(where, key, f"expected a number in [{lo}, {hi}], got {value!r}")
    return float(value)


def _unknown_keys(where: str, prefix: str, table: dict[str, Any], known: tuple[str, ...]) -> None:
    for key in table:
        if key not in known:
            raise _fail(where, f"{prefix}{key}", f"unknown key (known: {', '.join(known)})")


def _parse(raw: dict[str, Any], device: str, where: str) -> Mapping:
    """A mapping TOML's table checked key by key into a Mapping, the first fault raised (see load_mapping)."""
    _unknown_keys(where, "", raw, ("device", "speed", "defaults", "axes", "buttons"))
    if raw.get("device", device) != device:
        raise _fail(where, "device", f"this mapping is for {raw['device']!r}, not {device!r}")
    deadzone, expo = _defaults(where, raw.get("defaults", {}))
    components = _components(where, device, raw.get("axes", {}), deadzone, expo)
    buttons = _buttons(where, device, raw.get("buttons", {}))
    _check_one_function_per_button(where, buttons, components)
    return Mapping(
        device=device, components=components, buttons=buttons, **_speed(where, raw.get("speed", {})), source=where
    )


def _axis_name(where: str, device: str, key: str, value: Any) -> str:
    """`value` as one of the device's axis names."""
    axes_ok = DEVICE_NAMES[device][0]
    if value not in axes_ok:
        raise _fail(where, key, f"unknown {device} axis {value!r} (known: {', '.join(axes_ok)})")
    return str(value)


def _button_name(where: str, device: str, key: str, value: Any) -> str:
    """`value` as one of the device's button names, or "" (unmapped)."""
    if value == "":
        return ""
    buttons_ok = DEVICE_NAMES[device][1]
    if value not in buttons_ok:
        raise _fail(where, key, f"unknown {device} button {value!r} (known: {', '.join(buttons_ok)})")
    return str(value)


def _defaults(where: str, defaults: dict[str, Any]) -> tuple[float, float]:
    """The `[defaults]` table: (deadzone, expo) of every axis that does not set its own."""
    _unknown_keys(where, "defaults.", defaults, ("deadzone", "expo"))
    deadzone = _number(where, "defaults.deadzone", defaults.get("deadzone", 0.1), 0.0, 0.95)
    expo = _number(where, "defaults.expo", defaults.get("expo", 0.0), 0.0, 1.0)
    return deadzone, expo


def _components(where: str, device: str, axes: dict[str, Any], deadzone: float, expo: float) -> tuple[AxisMap, ...]:
    """The `[axes]` table: the six twist components in COMPONENTS order (an unmapped one reads zero)."""
    _unknown_keys(where, "axes.", axes, COMPONENTS)
    components = []
    for comp in COMPONENTS:
        spec = axes.get(comp)
        if spec is None:
            components.append(AxisMap(deadzone=deadzone, expo=expo))
        else:
            components.append(_component(where, device, f"axes.{comp}", spec, deadzone, expo))
    return tuple(components)


def _component(where: str, device: str, key: str, spec: Any, deadzone: float, expo: float) -> AxisMap:
    """One `axes.COMPONENT` entry: an axis name, or a table with an axis or a pair of buttons."""
    if isinstance(spec, str):
        spec = {"axis": spec}
    if not isinstance(spec, dict):
        raise _fail(where, key, "expected an axis name or a table { axis = ..., sign = ... }")
    _unknown_keys(where, f"{key}.", spec, ("axis", "minus", "buttons", "sign", "deadzone", "expo"))
    if ("axis" in spec) == ("buttons" in spec):
        raise _fail(where, key, "give either axis = NAME or buttons = [POSITIVE, NEGATIVE]")
    pair: tuple[str, str] = ("", "")
    if "buttons" in spec:
        b = spec["buttons"]
        if not isinstance(b, list) or len(b) != 2:
            raise _fail(where, f"{key}.buttons", "expected [POSITIVE, NEGATIVE] button names")
        pair = (
            _button_name(where, device, f"{key}.buttons", b[0]),
            _button_name(where, device, f"{key}.buttons", b[1]),
        )
    sign = spec.get("sign", 1)
    if sign not in (1, -1):
        raise _fail(where, f"{key}.sign", f"expected 1 or -1, got {sign!r}")
    return AxisMap(
        axis=_axis_name(where, device, f"{key}.axis", spec["axis"]) if "axis" in spec else "",
        minus=_axis_name(where, device, f"{key}.minus", spec["minus"]) if "minus" in spec else "",
        buttons=pair,
        sign=float(sign),
        deadzone=_number(where, f"{key}.deadzone", spec.get("deadzone", deadzone), 0.0, 0.95),
        expo=_number(where, f"{key}.expo", spec.get("expo", expo), 0.0, 1.0),
    )


def _buttons(where: str, device: str, buttons_raw: dict[str, Any]) -> dict[str, str]:
    """The `[buttons]` table: function -> button ("" where unmapped); a record button is required."""
    _unknown_keys(where, "buttons.", buttons_raw, FUNCTIONS)
    buttons = {f: _button_name(where, device, f"buttons.{f}", buttons_raw.get(f, "")) for f in FUNCTIONS}
    if not buttons["record"]:
        raise _fail(where, "buttons.record", "a record button is required")
    return buttons


def _check_one_function_per_button(where: str, buttons: dict[str, str], components: tuple[AxisMap, ...]) -> None:
    """Refuses a button used twice (by functions or axes), except the functions allowed to share one (_SHARED)."""
    claimed: dict[str, str] = {}
    used = [(f"buttons.{f}", b) for f, b in buttons.items() if b]
    used += [(f"axes.{c}.buttons", b) for c, m in zip(COMPONENTS, components, strict=True) for b in m.buttons if b]
    for key, button in used:
        if button in claimed and {key, claimed[button]} != _SHARED:
            raise _fail(where, key, f"button {button!r} is already used by {claimed[button]}")
        claimed[button] = key


def _speed(where: str, speed: dict[str, Any]) -> dict[str, Any]:
    """The `[speed]` table as Mapping's speed fields (max_linear, max_angular, scale, step, scale_range)."""
    _unknown_keys(where, "speed.", speed, ("linear", "angular", "scale", "step", "scale_range"))
    lo_hi = speed.get("scale_range", [0.25, 2.0])
    if not isinstance(lo_hi, list) or len(lo_hi) != 2:
        raise _fail(where, "speed.scale_range", "expected [LOWEST, HIGHEST]")
    lo = _number(where, "speed.scale_range", lo_hi[0], 0.01, 10.0)
    hi = _number(where, "speed.scale_range", lo_hi[1], lo, 10.0)
    return {
        "max_linear": _number(where, "speed.linear", speed.get("linear", 0.05), 1e-4, 0.5),
        "max_angular": _number(where, "speed.angular", speed.get("angular", 0.25), 1e-4, 3.0),
        "scale": _number(where, "speed.scale", speed.get("scale", 1.0), lo, hi),
        "step": _number(where, "speed.step", speed.get("step", 1.25), 1.0, 4.0),
        "scale_range": (lo, hi),
    }
