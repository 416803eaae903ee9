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
from demotape.robot.devices.gamepad import DeviceState, Gamepad, VirtualGamepad
from demotape.robot.devices.input_mapping import load_mapping, shape
from demotape.robot.devices.source import DeviceSource
from demotape.robot.devices.spacemouse import SpaceMouseParser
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


DISCARD_SCRIPT: dict[int, list[tuple[Any, ...]]] = {
    5: [("button", "a", True)],  # demo 0 starts
    6: [("button", "a", False)],
    15: [("button", "y", True)],  # discard while it records: it ends here and is dropped
    16: [("button", "y", False)],
    25: [("button", "a", True)],  # demo 1, kept
    26: [("button", "a", False)],
    40: [("button", "a", True)],
    41: [("button", "a", False)],
    45: [("button", "a", True)],  # demo 2, ended, then discarded
    46: [("button", "a", False)],
    55: [("button", "a", True)],
    56: [("button", "a", False)],
    57: [("button", "y", True)],
    58: [("button", "y", False), ("button", "y", True)],  # SDL sees the release and a second press
}


def test_the_discard_button_drops_the_latest_demo_and_keeps_it_in_the_file(tmp_path: Path) -> None:
    from demotape.recorder.curate import session_demos
    from demotape.recorder.edits import load_edits

    pad = ScriptedPad(DISCARD_SCRIPT)
    config = TeleopConfig(out_dir=tmp_path, minutes=60 / 30 / 60, realtime=False, camera_size=64)
    result = teleop_session(config, device=pad)
    assert result.discarded == (0, 2)
    demos = session_demos(result.path)
    assert len(demos.starts) == 3  # every demo is still in the recording
    log = load_edits(result.path, demos.session_id)
    assert log.state().dropped == {0, 2} and {e.by for e in log.edits} == {"discard button"}
    msgs = read_topics(result.path)
    stamps = [t for t, _ in msgs[topics.TELEOP_TWIST.name]]
    events = [(stamps.index(t), json.loads(m.data)["kind"]) for t, m in msgs[topics.EVENTS.name]]
    assert (15, "demo_discarded") in events and (57, "demo_discarded") in events
    assert (15, "demo_end") in events
    (summary,) = slice_sessions(SliceConfig(inputs=(result.path,), out_dir=tmp_path, minutes=(0.5,), val_fraction=0))
    assert (summary.images, summary.demos) == (15, 1)  # demo 1's 15 frames only


class _Keys:
    """Discard keys pressed on the given calls (one call a tick)."""

    def __init__(self, at: set[int]) -> None:
        self.at, self.calls = at, 0

    def pressed(self) -> bool:
        self.calls += 1
        return self.calls - 1 in self.at


def test_a_discard_key_drops_the_scripted_teachers_latest_demo(tmp_path: Path) -> None:
    from demotape.recorder import RecordConfig, record_session
    from demotape.recorder.curate import session_demos
    from demotape.recorder.edits import load_edits

    result = record_session(RecordConfig(out_dir=tmp_path, minutes=20 / 60, camera_size=64, seed=1), keys=_Keys({599}))  # type: ignore[arg-type]
    demos = session_demos(result.path)
    latest = len(demos.starts) - 1
    assert latest >= 0 and result.discarded == (latest,)
    (edit,) = load_edits(result.path, demos.session_id).edits
    assert (edit.op, edit.demos, edit.by) == ("drop", (latest,), "discard key")


def test_key_presses_read_a_terminal_s_discard_keys() -> None:
    import os
    import time

    from demotape.recorder.discard import KeyPresses

    read, write = os.pipe()
    keys = KeyPresses(read)
    try:
        assert not keys.pressed()
        os.write(write, b"xd")
        deadline = time.monotonic() + 2.0
        while not keys.pressed():
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert not keys.pressed()
    finally:
        keys.close()
        os.close(write)
        os.close(read)


class FaultyCamera:
    """The sim with a camera that stalls (no new frame: the last one again, with its stamp) for `stall` ticks
    and then freezes (new stamps, the same image) for `freeze` ticks."""

    def __init__(self, stall: range, freeze: range) -> None:
        from demotape.robot import SimConfig, SimRobot

        self.sim = SimRobot(SimConfig(64, 64))
        self.stall, self.freeze = stall, freeze
        self.k = 0
        self.last: Any = None
        self.stamps: dict[int, int] = {}

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sim, name)

    def observe(self) -> Any:
        import dataclasses

        obs = self.sim.observe()
        self.stamps[self.k] = obs.stamp_ns
        if self.k in self.stall and self.last is not None:
            obs = self.last
        elif self.k in self.freeze and self.last is not None:
            obs = dataclasses.replace(obs, image=self.last.image, jpeg=None)
        else:
            self.last = obs
        if self.k == self.freeze.start:
            self.last = obs
        self.k += 1
        return obs


def test_live_warnings_come_within_a_second_of_a_rate_drop_and_a_freeze(tmp_path: Path) -> None:
    moving = {0: [("button", "rightshoulder", True), ("axis", "leftx", 0.8)], 100: [("axis", "leftx", -0.8)]}
    camera = FaultyCamera(stall=range(40, 80), freeze=range(110, 150))
    lines: list[str] = []
    config = TeleopConfig(out_dir=tmp_path, minutes=180 / 30 / 60, realtime=False, camera_size=64)
    try:
        result = teleop_session(config, device=ScriptedPad(moving), robot=camera, warn=lines.append)  # type: ignore[arg-type]
    finally:
        camera.sim.close()
    assert [line for _, line in result.warnings] == lines
    said = {line.split(" ")[1]: stamp for stamp, line in result.warnings}
    assert said["at"] - camera.stamps[40] <= 1_000_000_000  # "camera at N Hz, below the configured 30 Hz"
    assert said["frozen:"] - camera.stamps[110] <= 1_000_000_000
    assert any("back at" in line for line in lines) and any("change again" in line for line in lines)


def test_a_person_at_a_varied_task_sees_its_nominal_scene_and_the_session_records_it(tmp_path: Path) -> None:
    import json

    from mcap.reader import make_reader

    from demotape.recorder.ros2 import deserialize
    from demotape.robot import Scene

    pad = ScriptedPad({5: [("button", "a", True)], 6: [("button", "a", False)]})
    config = TeleopConfig(out_dir=tmp_path, minutes=20 / 30 / 60, realtime=False, camera_size=32, task="cup-varied")
    result = teleop_session(config, device=pad)
    with open(result.path, "rb") as f:
        shown = [deserialize(m.data, s.name).data for s, _, m in make_reader(f).iter_messages(topics=["/scene"])]
    assert [json.loads(s) for s in shown] == [Scene().to_dict()]
