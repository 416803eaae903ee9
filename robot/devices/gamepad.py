"""Gamepads through SDL2's GameController API (pysdl2 + pysdl2-dll: SDL in a wheel, no system install).

SDL maps every known pad (Xbox, PlayStation, Switch, ...) onto one layout with named axes and buttons, which
is what mappings name (`input_mapping.GAMEPAD_AXES`). Hot-plug: `poll` returns None while no pad is attached
(the command source turns that into zero twist) and opens the pad again when one appears.
"""

from __future__ import annotations

import ctypes
import warnings
from typing import Any, NamedTuple, Protocol

from ..errors import RobotError
from .input_mapping import GAMEPAD_AXES, GAMEPAD_BUTTONS

_TRIGGERS = ("lefttrigger", "righttrigger")


class DeviceState(NamedTuple):
    """One reading of an input device: axes in [-1, 1] (triggers [0, 1]) and buttons, by mapping name."""

    axes: dict[str, float]
    buttons: dict[str, bool]


class InputDevice(Protocol):
    """A person's input device, read once a tick."""

    @property
    def name(self) -> str:
        """The attached device's name ("" while none is)."""
        ...

    def poll(self) -> DeviceState | None:
        """The current state, or None while the device is not attached."""
        ...

    def close(self) -> None:
        """Releases the device."""
        ...


_SDL: Any = None


def sdl() -> Any:
    """The `sdl2` module, initialised for game controllers without a window (imported on first use)."""
    global _SDL
    if _SDL is None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "Using SDL2 binaries from pysdl2-dll"
                import sdl2
        except ImportError as err:
            raise RobotError(f"gamepads need pysdl2 and pysdl2-dll: pip install 'demotape[teleop]' ({err})") from None
        # Without a window SDL only delivers joystick input when told to read it in the background.
        sdl2.SDL_SetHint(sdl2.SDL_HINT_JOYSTICK_ALLOW_BACKGROUND_EVENTS, b"1")
        if sdl2.SDL_Init(sdl2.SDL_INIT_GAMECONTROLLER | sdl2.SDL_INIT_JOYSTICK | sdl2.SDL_INIT_EVENTS) != 0:
            raise RobotError(f"SDL could not start its game controller support: {sdl2.SDL_GetError().decode()}")
        _SDL = sdl2
    return _SDL


def _pump(s: Any) -> None:
    """Lets SDL read the devices and drains its event queue (hot-plug arrives there; state is read directly)."""
    s.SDL_GameControllerUpdate()
    event = s.SDL_Event()
    while s.SDL_PollEvent(ctypes.byref(event)):
        pass


def list_gamepads() -> list[str]:
    """The names of the game controllers SDL sees now, in index order."""
    s = sdl()
    _pump(s)
    names = []
    for i in range(s.SDL_NumJoysticks()):
        if s.SDL_IsGameController(i):
            name = s.SDL_GameControllerNameForIndex(i)
            names.append(name.decode(errors="replace") if name else f"controller {i}")
    return names


class Gamepad:
    """A game controller read through SDL.

    Args:
        name: the controller to use: its name as `demotape devices` lists it, a substring of it, or ""
            for the first one attached.
        require: fail at once when no matching controller is attached (otherwise wait for one).

    Raises:
        RobotError: pysdl2 is missing, or `require` and no matching controller is attached.
    """

    def __init__(self, name: str = "", require: bool = True) -> None:
        self._s = sdl()
        self._want = name
        self._handle: Any = None
        self._name = ""
        self._axis_ids = {a: self._s.SDL_GameControllerGetAxisFromString(a.encode()) for a in GAMEPAD_AXES}
        self._button_ids = {b: self._s.SDL_GameControllerGetButtonFromString(b.encode()) for b in GAMEPAD_BUTTONS}
        _pump(self._s)
        if not self._open() and require:
            seen = list_gamepads()
            what = f"no gamepad matching {name!r}" if name else "no gamepad"
            raise RobotError(f"{what} is attached (seen: {', '.join(seen) or 'none'}); see `demotape devices`")

    @property
    def name(self) -> str:
        return self._name if self._handle is not None else ""

    def _open(self) -> bool:
        s = self._s
        for i in range(s.SDL_NumJoysticks()):
            if not s.SDL_IsGameController(i):
                continue
            raw = s.SDL_GameControllerNameForIndex(i)
            name = raw.decode(errors="replace") if raw else f"controller {i}"
            if self._want and self._want.lower() not in name.lower():
                continue
            handle = s.SDL_GameControllerOpen(i)
            if handle:
                self._handle, self._name = handle, name
                return True
        return False

    def poll(self) -> DeviceState | None:
        s = self._s
        _pump(s)
        if self._handle is not None and not s.SDL_GameControllerGetAttached(self._handle):
            s.SDL_GameControllerClose(self._handle)
            self._handle = None
        if self._handle is None and not self._open():
            return None
        h = self._handle
        axes = {a: s.SDL_GameControllerGetAxis(h, i) / 32767.0 for a, i in self._axis_ids.items()}
        axes = {a: max(-1.0, min(1.0, v)) for a, v in axes.items()}
        buttons = {b: bool(s.SDL_GameControllerGetButton(h, i)) for b, i in self._button_ids.items()}
        return DeviceState(axes, buttons)

    def close(self) -> None:
        if self._handle is not None:
            self._s.SDL_GameControllerClose(self._handle)
            self._handle = None


class VirtualGamepad:
    """An SDL virtual game controller (SDL_JoystickAttachVirtual): a pad with no hardware behind it, read by
    `Gamepad` through the same SDL code paths as a real one. For tests, benchmarks and scripted takeovers.

    Axes take [-1, 1] (triggers [0, 1]) and buttons booleans, by mapping name.
    """

    def __init__(self) -> None:
        s = self._s = sdl()
        self._index = s.SDL_JoystickAttachVirtual(
            s.SDL_JOYSTICK_TYPE_GAMECONTROLLER, len(GAMEPAD_AXES), len(GAMEPAD_BUTTONS), 0
        )
        if self._index < 0:
            raise RobotError(f"SDL could not attach a virtual controller: {s.SDL_GetError().decode()}")
        self._joystick = s.SDL_JoystickOpen(self._index)
        self._axes = {a: s.SDL_GameControllerGetAxisFromString(a.encode()) for a in GAMEPAD_AXES}
        self._buttons = {b: s.SDL_GameControllerGetButtonFromString(b.encode()) for b in GAMEPAD_BUTTONS}
        _pump(s)

    def set_axis(self, name: str, value: float) -> None:
        """Moves an axis to `value` in [-1, 1] (a trigger: in [0, 1]), which `Gamepad` then reads back."""
        if name in _TRIGGERS:
            # SDL maps the joystick's whole range -32768..32767 onto a trigger's 0..1: 0 is half pressed.
            raw = round(-32768 + max(0.0, min(1.0, value)) * 65535)
        else:
            raw = round(max(-1.0, min(1.0, value)) * 32767)
        self._s.SDL_JoystickSetVirtualAxis(self._joystick, self._axes[name], raw)

    def set_button(self, name: str, pressed: bool) -> None:
        """Presses or releases a button."""
        self._s.SDL_JoystickSetVirtualButton(self._joystick, self._buttons[name], int(pressed))

    def detach(self) -> None:
        """Unplugs it (what a pulled cable or a flat battery looks like to SDL)."""
        if self._joystick is not None:
            self._s.SDL_JoystickClose(self._joystick)
            self._s.SDL_JoystickDetachVirtual(self._index)
            self._joystick = None
            _pump(self._s)
