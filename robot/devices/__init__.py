"""The devices wing: a person's input devices (SDL gamepads, HID SpaceMice), their mappings and the command
source that reads them."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .gamepad import DeviceState, Gamepad, InputDevice
    from .input_mapping import DEVICE_NAMES, Mapping, load_mapping
    from .open import open_device
    from .source import DeviceSource
    from .spacemouse import SpaceMouse

__all__ = [
    "DEVICE_NAMES",
    "DeviceSource",
    "DeviceState",
    "Gamepad",
    "InputDevice",
    "Mapping",
    "SpaceMouse",
    "load_mapping",
    "open_device",
]

__getattr__, __dir__ = exports(__name__, __file__)
