"""A person's input device by kind and name: the one place `teleop` and `deploy --takeover` open one."""

from __future__ import annotations

from ..errors import RobotError
from .gamepad import InputDevice
from .input_mapping import DEVICE_NAMES


def open_device(kind: str, name: str = "", require: bool = True) -> InputDevice:
    """A gamepad (SDL) or SpaceMouse (HID) by kind and name.

    Raises:
        RobotError: an unknown kind, or (with `require`) no such device connected.
    """
    if kind == "gamepad":
        from .gamepad import Gamepad

        return Gamepad(name, require=require)
    if kind == "spacemouse":
        from .spacemouse import SpaceMouse

        return SpaceMouse(name, require=require)
    raise RobotError(f"unknown input device {kind!r} (known: {', '.join(DEVICE_NAMES)})")
