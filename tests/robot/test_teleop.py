"""A person at the controls, without a device on the machine: SDL's virtual game controller stands in for a
gamepad (read through the same SDL calls as a real one), synthetic HID reports for a SpaceMouse."""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from demotape.dataset import SliceConfig, slice_sessions
from demotape.recorder import topics
from demotape.recorder.teleop import TeleopConfig, teleop_session
from demotape.robot import RobotError
from demotape.robot.device_source import DeviceSource
from demotape.robot.gamepad import DeviceState, Gamepad, VirtualGamepad
from demotape.robot.input_mapping import load_mapping, shape
from demotape.robot.spacemouse import SpaceMouseParser
from tests._mcap import read_topics

pytest.importorskip("sdl2", reason="gamepad tests need pysdl2 and pysdl2-dll (pip install 'demotape[teleop]')")


class ScriptedPad:
    """A real `Gamepad` on an SDL virtual controller, whose sticks and buttons follow a per-tick script.

    script: tick -> list of ("axis"|"button", name, value) or ("detach",) / ("attach",).
    """

    def __init__(self, script: dict[int, list[tuple[Any, ...]]]) -> None:
        self.virtual: VirtualGamepad | None = VirtualGamepad()
        self.pad = Gamepad()
        self.script = script
        self.tick = 0

    @property
    def name(self) -> str:
        return self.pad.name

    def poll(self) -> DeviceState | None:
        for step in self.script.get(self.tick, []):
            if step[0] == "detach":
                assert self.virtual is not None
                self.virtual.detach()
                self.virtual = None
            elif step[0] == "attach":
                self.virtual = VirtualGamepad()
            elif step[0] == "axis":
                assert self.virtual is not None
                self.virtual.set_axis(step[1], step[2])
            else:
                assert self.virtual is not None
                self.virtual.set_button(step[1], step[2])
        self.tick += 1
        return self.pad.poll()

    def close(self) -> None:
        self.pad.close()
        if self.virtual is not None:
            self.virtual.detach()


SCRIPT: dict[int, list[tuple[Any, ...]]] = {
    3: [("button", "rightshoulder", True), ("axis", "leftx", 0.8)],
    5: [("button", "a", True)],  # record on
    6: [("button", "a", False)],
    20: [("button", "rightshoulder", False)],  # deadman released: zero twist, demo goes on
    25: [("button", "rightshoulder", True), ("axis", "lefty", -0.5)],
    30: [("button", "a", True)],  # record off
    31: [("button", "a", False)],
    35: [("detach",)],  # unplugged: zero twist
    45: [("attach",)],
    46: [("button", "rightshoulder", True), ("axis", "righttrigger", 1.0)],
    50: [("button", "a", True)],  # a second demo, still running at the end
    51: [("button", "a", False)],
}


@pytest.fixture(scope="module")
def teleop_run(tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp("teleop")
    pad = ScriptedPad(SCRIPT)
    config = TeleopConfig(out_dir=out, minutes=60 / 30 / 60, realtime=False, camera_size=64)
    result = teleop_session(config, device=pad)
    return result, read_topics(result.path)


def test_twists_follow_the_axes_through_the_mapping(teleop_run: Any) -> None:
    result, msgs = teleop_run
    m = load_mapping("gamepad")
    vx = [(msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z) for _, msg in msgs[topics.TELEOP_TWIST.name]]
    assert len(vx) == 60 == result.frames
    raw = round(0.8 * 32767) / 32767
    full = shape(raw, 0.12, 0.3) * m.max_linear
    assert vx[2] == (0.0, 0.0, 0.0)  # before the deadman is held
    assert all(v[0] == pytest.approx(full, abs=1e-12) for v in vx[3:20])  # the tick the axis moved, and on
    assert all(v == (0.0, 0.0, 0.0) for v in vx[20:25])  # deadman released
    assert vx[25][1] == pytest.approx(shape(round(-0.5 * 32767) / 32767, 0.12, 0.3) * m.max_linear, abs=1e-12)
    assert all(v == (0.0, 0.0, 0.0) for v in vx[35:46])  # detached, and the tick it came back
    assert vx[46][2] == pytest.approx(m.max_linear)  # right trigger: full speed forward


def test_demos_start_and_stop_on_the_button(teleop_run: Any) -> None:
    result, msgs = teleop_run
    button = [(t, msg.data) for t, msg in msgs[topics.RECORDING.name]]
    stamps = [t for t, _ in msgs[topics.TELEOP_TWIST.name]]
    on = {stamps.index(t) for t, v in button if v}
    changes = [(stamps.index(t), v) for (t, v), (_, prev) in zip(button[1:], button[:-1], strict=True) if v != prev]
    assert changes == [(5, True), (30, False), (50, True)]
    assert 5 in on and result.demos == 2
    assert result.recorded_s == pytest.approx((25 + 10) / 30)
    meta = json.loads(_metadata(result.path)["operator"])
    assert meta["device"] == "gamepad" and meta["mapping"]["buttons"]["record"] == "a"


def test_unplugging_is_an_event_and_loses_nothing(teleop_run: Any) -> None:
    _, msgs = teleop_run
    stamps = [t for t, _ in msgs[topics.TELEOP_TWIST.name]]
    events = [(stamps.index(t), json.loads(msg.data)["kind"]) for t, msg in msgs[topics.EVENTS.name]]
    assert (35, "device_lost") in events and (45, "device_back") in events
    assert [k for _, k in events if k.startswith("demo")] == ["demo_start", "demo_end", "demo_start"]
    assert len(msgs[topics.IMAGE.name]) == 60  # every tick's frame, through the outage


def test_slice_turns_a_teleop_session_into_a_shard(teleop_run: Any, tmp_path: Path) -> None:
    result, _ = teleop_run
    (summary,) = slice_sessions(SliceConfig(inputs=(result.path,), out_dir=tmp_path, minutes=(0.5,), val_fraction=0))
    assert (summary.images, summary.demos) == (35, 2)  # 25 frames of the first demo, 10 of the second


@pytest.mark.parametrize("trigger", ["lefttrigger", "righttrigger"])
def test_a_virtual_trigger_reads_back_as_set(trigger: str) -> None:
    # SDL maps the joystick's whole range onto a trigger's 0..1, so a naive 0 would read half pressed.
    virtual = VirtualGamepad()
    pad = Gamepad()
    try:
        for value in (0.0, 0.5, 1.0, 0.0):
            virtual.set_axis(trigger, value)
            state = pad.poll()
            assert state is not None
            assert state.axes[trigger] == pytest.approx(value, abs=1 / 32767)  # SDL's 16-bit quantisation
    finally:
        pad.close()
        virtual.detach()


def _metadata(path: Path) -> dict[str, str]:
    with open(path, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "demotape.session":
                return dict(record.metadata)
    raise AssertionError("no session metadata")


def test_speed_scale_buttons_step_within_the_range() -> None:
    pad = ScriptedPad({0: [("button", "rightshoulder", True), ("axis", "leftx", 1.0)]})
    src = DeviceSource(pad)
    try:
        obs: Any = None
        assert src.act(obs).teleop.vx == pytest.approx(0.05)
        for _ in range(5):  # five presses up: 1.25**3 > 2 is capped at the range's top, 2
            pad.virtual.set_button("dpup", True)  # type: ignore[union-attr]
            src.act(obs)
            pad.virtual.set_button("dpup", False)  # type: ignore[union-attr]
            src.act(obs)
        assert src.scale == 2.0 and src.act(obs).teleop.vx == pytest.approx(0.1)
    finally:
        pad.close()


# -- SpaceMouse: the HID parser the device path runs ---------------------------------------------------


def test_spacemouse_reports_parse_old_and_new_layouts() -> None:
    p = SpaceMouseParser()
    p.feed(bytes([1]) + struct.pack("<3h", 350, -175, 0))  # old: translation only
    p.feed(bytes([2]) + struct.pack("<3h", 0, 0, 700))  # rotation, clipped at full scale
    p.feed(bytes([3, 0b10, 0]))  # right button
    s = p.state()
    assert s.axes == {"x": 1.0, "y": -0.5, "z": 0.0, "rx": 0.0, "ry": 0.0, "rz": 1.0}
    assert s.buttons == {"left": False, "right": True}
    p.feed(bytes([1]) + struct.pack("<6h", 0, 0, 35, -35, 0, 0))  # new: all six axes in one report
    assert p.state().axes == {"x": 0.0, "y": 0.0, "z": 0.1, "rx": -0.1, "ry": 0.0, "rz": 0.0}
    p.feed(b"\x07\x01")  # unknown report id: ignored
    p.feed(b"")
    assert p.state().axes["z"] == 0.1


def test_spacemouse_state_through_the_default_mapping() -> None:
    p = SpaceMouseParser()
    p.feed(bytes([1]) + struct.pack("<6h", 350, 0, 0, 0, 0, -350))
    twist = load_mapping("spacemouse").twist(p.state().axes, p.state().buttons, 1.0)
    assert twist.vx == pytest.approx(0.05) and twist.wz == pytest.approx(-0.25)
    assert np.allclose(twist[1:5], 0.0)


# -- bad input: one line naming the file and the key ------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[axes]\nvx = "leftz"\n[buttons]\nrecord = "a"\n', "axes.vx.axis: unknown gamepad axis 'leftz'"),
        ('[buttons]\nrecord = "q"\n', "buttons.record: unknown gamepad button 'q'"),
        ('[buttons]\nrecord = "a"\ndeadman = "a"\n', "buttons.deadman: button 'a' is already used by buttons.record"),
        ('[axes]\nwz = { buttons = ["a", "b"] }\n[buttons]\nrecord = "a"\n', "axes.wz.buttons: button 'a'"),
        ('[axes]\nvx = { axis = "leftx", sign = 2 }\n[buttons]\nrecord = "a"\n', "axes.vx.sign: expected 1 or -1"),
        ('[buttons]\nrecord = "a"\n[speed]\nlinear = 5\n', "speed.linear: expected a number"),
        ('[buttons]\nrecord = "a"\nfire = "b"\n', "buttons.fire: unknown key"),
        ("[buttons]\n", "buttons.record: a record button is required"),
    ],
)
def test_bad_mappings_name_the_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "pad.toml"
    path.write_text(text)
    with pytest.raises(RobotError) as err:
        load_mapping("gamepad", path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)
    assert "\n" not in str(err.value)


def test_a_device_that_is_not_there_is_one_line() -> None:
    with pytest.raises(RobotError, match=r"no gamepad matching 'Nonexistent Pad 9000' is attached"):
        Gamepad("Nonexistent Pad 9000")
