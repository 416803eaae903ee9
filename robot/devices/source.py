"""A person's input device as the loop's command source: device state -> mapping -> twist and buttons.

Rules (docs/teleop.md):
- `record` toggles the demonstration on each press (rising edge), as the paper's operator did;
- `deadman`, where mapped, must be held for any motion: released, the twist is zero (the demo state stays);
- `speed_up` / `speed_down` scale the full-stick speeds by the mapping's step within its range;
- `takeover` held marks the command as the operator's (deploy with an operator at the controls);
- `discard` (teleop, `discard=True`) asks for the latest demonstration to be dropped: a demo in progress
  ends there, and the command carries `discard` for the recorder to mark it in the session's edits;
- a device that disappears commands zero twist at once and ends a demonstration in progress (the session
  keeps recording); it is picked up again when it returns. Both are recorded as events.
"""

from __future__ import annotations

from ..command import Command, Event
from ..types import Observation, Twist
from .gamepad import DeviceState, InputDevice
from .input_mapping import Mapping, load_mapping


class DeviceSource:
    """Commands from an input device through a mapping.

    Args:
        device: the device (`Gamepad`, `SpaceMouse`, or any `InputDevice`).
        mapping: its mapping; None is the shipped default for `mapping_device`.
        mapping_device: "gamepad" or "spacemouse" (which default mapping to load).
        discard: the discard button acts (teleop; off in deploy, where it may share the takeover button).
    """

    def __init__(
        self,
        device: InputDevice,
        mapping: Mapping | None = None,
        mapping_device: str = "gamepad",
        discard: bool = False,
    ) -> None:
        self.device = device
        self.mapping = mapping or load_mapping(mapping_device)
        self.scale = self.mapping.scale
        self.recording = False
        self.takeover = False
        self.connected = True
        self.demos_started = 0
        self.discard = discard
        self._pressed: dict[str, bool] = {}
        self._events: list[Event] = []
        self.last_state: DeviceState | None = None

    def poll_events(self) -> list[Event]:
        """Events since the last call (the loop records them on /events)."""
        out, self._events = self._events, []
        return out

    def _edge(self, state: DeviceState, function: str) -> bool:
        button = self.mapping.buttons.get(function, "")
        if not button:
            return False
        now = state.buttons.get(button, False)
        was = self._pressed.get(function, False)
        self._pressed[function] = now
        return now and not was

    def _held(self, state: DeviceState, function: str) -> bool:
        button = self.mapping.buttons.get(function, "")
        return bool(button) and state.buttons.get(button, False)

    def act(self, obs: Observation) -> Command:
        """This tick's twist and buttons (zero twist while the device is gone or the deadman released)."""
        state = self.device.poll()
        self.last_state = state
        if state is None:
            if self.connected:
                self.connected = False
                self._events.append(Event("device_lost", f"{self.mapping.device} disconnected: zero twist"))
                if self.recording:
                    self._events.append(Event("demo_end", "demonstration ended: device lost"))
            self.recording = self.takeover = False
            self._pressed.clear()  # a button held while it comes back is not a press
            return Command()
        if not self.connected:
            self.connected = True
            self._events.append(Event("device_back", f"{self.mapping.device} connected: {self.device.name}"))
            self._seed_buttons(state)
            return Command()
        if self._edge(state, "record"):
            self.recording = not self.recording
            self.demos_started += self.recording
            self._events.append(Event("demo_start" if self.recording else "demo_end", "record button"))
        discard = self.discard and self._edge(state, "discard")
        if discard and self.recording:
            self.recording = False
            self._events.append(Event("demo_end", "demonstration ended: discard button"))
        lo, hi = self.mapping.scale_range
        if self._edge(state, "speed_up"):
            self.scale = min(hi, self.scale * self.mapping.step)
            self._events.append(Event("speed_scale", f"speed scale {self.scale:.2f}"))
        if self._edge(state, "speed_down"):
            self.scale = max(lo, self.scale / self.mapping.step)
            self._events.append(Event("speed_scale", f"speed scale {self.scale:.2f}"))
        self.takeover = self._held(state, "takeover")
        live = not self.mapping.buttons.get("deadman") or self._held(state, "deadman")
        twist = self.mapping.twist(state.axes, state.buttons, self.scale) if live else Twist()
        return Command(twist, self.recording, takeover=self.takeover, discard=discard)

    def _seed_buttons(self, state: DeviceState) -> None:
        for function in self.mapping.buttons:
            self._pressed[function] = self._held(state, function)

    def close(self) -> None:
        """Releases the device."""
        self.device.close()
