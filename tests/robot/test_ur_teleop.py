"""`teleop` on a UR arm without one: a real Gamepad on SDL's virtual controller drives UrRobot (the fake
controller, a video file as the wrist camera) through recorder.teleop.teleop_session; the file passes the
sim sessions' checks, and a protective stop mid-demo stops the arm within its tick and loses nothing."""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import Reader as BagReader

from demotape.recorder import topics as T
from demotape.recorder.info import inspect_mcap
from demotape.recorder.ros2 import deserialize
from demotape.recorder.teleop import TeleopConfig, teleop_session
from demotape.robot import UrRobot

from .fake_rtde import FakeController
from .test_ur import PER_TICK, messages, twists

pytest.importorskip("sdl2", reason="the virtual gamepad needs pysdl2 and pysdl2-dll (pip install 'demotape[teleop]')")

from .test_teleop import ScriptedPad

WORKSPACE = Path(__file__).parents[2] / "robot" / "default_workspace.toml"
SCRIPT: dict[int, list[tuple[Any, ...]]] = {
    2: [("button", "rightshoulder", True), ("axis", "leftx", 0.6)],  # deadman held, stick right
    4: [("button", "a", True)],  # record on
    5: [("button", "a", False)],
    24: [("button", "a", True)],  # record off
    25: [("button", "a", False)],
}


def run(ur: Callable[..., tuple[UrRobot, FakeController]], out: Path, script: dict[int, list[tuple[Any, ...]]]) -> Any:
    robot, fake = ur()
    config = TeleopConfig(out_dir=out, minutes=36 / 30 / 60, workspace=WORKSPACE)
    with robot:
        result = teleop_session(config, device=ScriptedPad(script), robot=robot)
    return result, fake


def test_a_person_drives_urrobot_and_the_file_passes_the_checks(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    result, fake = run(ur, tmp_path, SCRIPT)
    assert result.demos == 1 and not result.interrupted
    counts: Counter[str] = Counter()
    with BagReader(result.path) as bag:
        assert {c.topic: c.msgtype for c in bag.connections} == {t.name: t.msgtype for t in T.TELEOP_TOPICS}
        for conn, _, raw in bag.messages():
            deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
    assert all(counts[t] == 36 for t in PER_TICK) and counts[T.IMAGE.name] == result.frames
    info = inspect_mcap(result.path)
    meta = info["metadata"]["demotape.session"]
    assert info["complete"] and info["demos"] == 1
    assert meta["robot"] == "ur:ur5e" and json.loads(meta["operator"])["device"] == "gamepad"
    assert json.loads(meta["robot_backend"])["serial"] == fake.serial
    # The stick drove the camera towards image-right through speedL.
    teleop = twists(messages(result.path), T.TELEOP_TWIST.name)
    assert teleop[10, 0] > 0 and any(xd[0] != 0 or xd[1] != 0 for _, xd in fake.speedl_sent())
    assert fake.names()[-4:][:2] == ["speedStop", "stopScript"]


class StopAt(ScriptedPad):
    """The scripted pad, and a protective stop injected while the pad is read at tick `at` (inside that
    tick's command source, before its command)."""

    def __init__(self, script: dict[int, list[tuple[Any, ...]]], fake: FakeController, at: int) -> None:
        super().__init__(script)
        self.fake, self.at, self.injected_ns = fake, at, 0

    def poll(self) -> Any:
        if self.tick == self.at:
            self.injected_ns = time.time_ns()  # this backend's session clock
            self.fake.inject("protective_stop")
        return super().poll()


def test_a_protective_stop_during_a_demo_stops_the_arm_in_its_tick(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur()
    pad = StopAt(SCRIPT, fake, 14)
    with robot:
        result = teleop_session(TeleopConfig(tmp_path, minutes=36 / 30 / 60, workspace=WORKSPACE), pad, robot)
    msgs = messages(result.path)
    applied = twists(msgs, T.ROBOT_TWIST.name)
    stamps = np.array([t for t, _ in msgs[T.ROBOT_TWIST.name]])
    k = int(np.searchsorted(stamps, pad.injected_ns, side="right")) - 1
    assert len(applied) == 36 and np.abs(applied[:k]).sum() > 0 and np.all(applied[k:] == 0)
    events = [(t, json.loads(m.data)["kind"]) for t, m in msgs[T.EVENTS.name]]
    assert (stamps[k], "protective_stop") in events
    info = inspect_mcap(result.path)
    assert info["complete"] and info["demos"] == 1  # the demo before and after the stop is all there
    assert len(fake.speedl_sent()) == k
