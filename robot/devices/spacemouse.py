"""3Dconnexion SpaceMouse through HID (hidapi), parsed here from the raw reports.

Reports (little-endian int16, about +-350 at full deflection):
- id 1, 6 data bytes: x, y, z (older devices); id 1, 12 data bytes: x, y, z, rx, ry, rz (newer devices);
- id 2, 6 data bytes: rx, ry, rz;
- id 3: a button bitmask (bit 0 the left button, bit 1 the right).
Axes as the device reports them: x right, y towards the user, z down; rx ry rz about those.
Hot-plug: `poll` returns None while the device is gone and opens it again (at most twice a second).
"""

from __future__ import annotations

import struct
import time
from typing import Any

from ..errors import RobotError
from .gamepad import DeviceState
from .input_mapping import SPACEMOUSE_AXES, SPACEMOUSE_BUTTONS

FULL_SCALE = 350.0
# (vendor id, product id) of 3Dconnexion 6-DoF devices: the Logitech-era ids and 3Dconnexion's own.
KNOWN_IDS = {
    (0x046D, 0xC603): "SpaceMouse Plus XT",
    (0x046D, 0xC605): "CADman",
    (0x046D, 0xC606): "SpaceMouse Classic",
    (0x046D, 0xC621): "SpaceBall 5000",
    (0x046D, 0xC623): "SpaceTraveler",
    (0x046D, 0xC625): "SpacePilot",
    (0x046D, 0xC626): "SpaceNavigator",
    (0x046D, 0xC627): "SpaceExplorer",
    (0x046D, 0xC628): "SpaceNavigator for Notebooks",
    (0x046D, 0xC629): "SpacePilot Pro",
    (0x046D, 0xC62B): "SpaceMouse Pro",
    (0x256F, 0xC62E): "SpaceMouse Wireless (cabled)",
    (0x256F, 0xC62F): "SpaceMouse Wireless (receiver)",
    (0x256F, 0xC631): "SpaceMouse Pro Wireless (cabled)",
    (0x256F, 0xC632): "SpaceMouse Pro Wireless (receiver)",
    (0x256F, 0xC633): "SpaceMouse Enterprise",
    (0x256F, 0xC635): "SpaceMouse Compact",
    (0x256F, 0xC652): "3Dconnexion Universal Receiver",
}
_REOPEN_S = 0.5


class SpaceMouseParser:
    """Folds raw HID reports into the device's current axes and buttons (the same code the device path runs)."""

    def __init__(self) -> None:
        self.axes = dict.fromkeys(SPACEMOUSE_AXES, 0.0)
        self.buttons = dict.fromkeys(SPACEMOUSE_BUTTONS, False)

    def feed(self, report: bytes | list[int]) -> None:
        """Applies one report (its first byte the report id); unknown or short reports are ignored."""
        data = bytes(report)
        if len(data) < 2:
            return
        rid, body = data[0], data[1:]
        if rid == 1 and len(body) >= 6:
            names = SPACEMOUSE_AXES if len(body) >= 12 else SPACEMOUSE_AXES[:3]
            self._axes(names, body)
        elif rid == 2 and len(body) >= 6:
            self._axes(SPACEMOUSE_AXES[3:], body)
        elif rid == 3:
            mask = int.from_bytes(body[:4].ljust(4, b"\0"), "little")
            for bit, name in enumerate(SPACEMOUSE_BUTTONS):
                self.buttons[name] = bool(mask >> bit & 1)

    def _axes(self, names: tuple[str, ...], body: bytes) -> None:
        values = struct.unpack_from(f"<{len(names)}h", body)
        for name, v in zip(names, values, strict=True):
            self.axes[name] = max(-1.0, min(1.0, v / FULL_SCALE))

    def state(self) -> DeviceState:
        """The current reading."""
        return DeviceState(dict(self.axes), dict(self.buttons))


def _hid() -> Any:
    try:
        import hid
    except ImportError as err:
        raise RobotError(f"SpaceMice need hidapi: pip install 'demotape[teleop]' ({err})") from None
    return hid


def list_spacemice() -> list[tuple[str, str]]:
    """(name, HID path) of every attached 3Dconnexion device."""
    found = []
    for info in _hid().enumerate():
        key = (info["vendor_id"], info["product_id"])
        if key in KNOWN_IDS:
            name = info.get("product_string") or KNOWN_IDS[key]
            found.append((str(name), info["path"].decode(errors="replace")))
    return found


class SpaceMouse:
    """A SpaceMouse read through hidapi, non-blocking.

    Args:
        name: the device to use (a substring of its name or its HID path; "" for the first one).
        require: fail at once when none is attached (otherwise wait for one).
    """

    def __init__(self, name: str = "", require: bool = True) -> None:
        self._hid = _hid()
        self._want = name
        self._dev: Any = None
        self._name = ""
        self._parser = SpaceMouseParser()
        self._next_try = 0.0
        if not self._open() and require:
            seen = [n for n, _ in list_spacemice()]
            what = f"no SpaceMouse matching {name!r}" if name else "no SpaceMouse"
            raise RobotError(f"{what} is attached (seen: {', '.join(seen) or 'none'}); see `demotape devices`")

    @property
    def name(self) -> str:
        return self._name if self._dev is not None else ""

    def _open(self) -> bool:
        self._next_try = time.monotonic() + _REOPEN_S
        for name, path in list_spacemice():
            if self._want and self._want.lower() not in name.lower() and self._want != path:
                continue
            try:
                dev = self._hid.device()
                dev.open_path(path.encode())
                dev.set_nonblocking(1)
            except OSError:
                continue
            self._dev, self._name, self._parser = dev, name, SpaceMouseParser()
            return True
        return False

    def poll(self) -> DeviceState | None:
        if self._dev is None and (time.monotonic() < self._next_try or not self._open()):
            return None
        try:
            while report := self._dev.read(64):
                self._parser.feed(report)
        except OSError:  # unplugged
            self.close()
            return None
        return self._parser.state()

    def close(self) -> None:
        if self._dev is not None:
            try:
                self._dev.close()
            finally:
                self._dev = None
