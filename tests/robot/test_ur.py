"""UrRobot through the one control loop (recorder.run_session) against the fake controller, with a video
file as the wrist camera: the session files pass the sim sessions' checks, and every fault stops the arm
within one tick without losing what was recorded."""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as BagReader

from demotape.cli import _raise_keyboard_interrupt, main
from demotape.recorder import SESSION_METADATA, LoopConfig, SessionOutcome, robot_session_metadata, run_session
from demotape.recorder import topics as T
from demotape.recorder.info import inspect_mcap
from demotape.recorder.ros2 import deserialize
from demotape.robot import Command, Observation, RobotError, SimRobot, Twist, UrRobot, connect_rtde, load_workspace
from demotape.robot.geometry import matrix_from_quat_xyzw

from .fake_rtde import FakeController, tcp_transform

PER_TICK = [T.TELEOP_TWIST.name, T.SAFETY_TWIST.name, T.ROBOT_TWIST.name, T.EE_POSE.name, T.JOINT_STATES.name]
TWIST = Twist(0.03, -0.02, 0.01, 0.0, 0.0, 0.1)  # ee frame: inside the default workspace for 1-2 s


class PatternSource:
    """A scripted operator: a fixed twist, the record button on during `demo` ticks; `at[k]` runs before tick
    k's command (a fault injected there must stop that very tick)."""

    def __init__(self, at: dict[int, Callable[[], None]] | None = None, demo: range | None = None) -> None:
        self.at = at or {}
        self.demo = demo
        self.ticks = 0

    def act(self, obs: Observation) -> Command:
        if self.ticks in self.at:
            self.at[self.ticks]()
        recording = self.demo is None or self.ticks in self.demo
        self.ticks += 1
        return Command(teleop=TWIST, recording=recording)


def record(robot: UrRobot, out: Path, source: Any, ticks: int) -> SessionOutcome:
    workspace = load_workspace(None)
    started, sid = datetime.now(UTC), uuid.uuid4().hex
    meta = {SESSION_METADATA: robot_session_metadata("teleop", robot, sid, started, workspace)}
    return run_session(robot, source, workspace, out / "s.mcap", T.TELEOP_TOPICS, meta, LoopConfig(ticks))


def messages(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message decoded by the mcap library's own ROS 2 decoder, per topic: (log_time, message)."""
    out: dict[str, list[tuple[int, Any]]] = {}
    with open(path, "rb") as f:
        for _, channel, message, decoded in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def twists(msgs: dict[str, list[tuple[int, Any]]], topic: str) -> np.ndarray:
    return np.array([[m.twist.linear.x, m.twist.linear.y, m.twist.linear.z, m.twist.angular.x,
                      m.twist.angular.y, m.twist.angular.z] for _, m in msgs[topic]])  # fmt: skip


def test_ur_session_passes_the_sim_session_checks(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot, fake = ur()
    done = record(robot, tmp_path, PatternSource(demo=range(5, 35)), 45)
    with open(done.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and reader.get_header().profile == "ros2"
        assert {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()} == {
            t.name: t.msgtype for t in T.TELEOP_TOPICS
        }
        for _, _, message, decoded in reader.iter_decoded_messages():
            if hasattr(decoded, "header"):
                stamp = decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec
                assert stamp == message.log_time == message.publish_time
    counts: Counter[str] = Counter()
    with BagReader(done.path) as bag:
        for conn, _, raw in bag.messages():
            deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
    assert all(counts[t] == 45 for t in PER_TICK)
    # One image per new camera frame: every tick on an idle host, fewer on a loaded one (the loop takes the
    # newest frame and records each frame once).
    assert 15 <= counts[T.IMAGE.name] == done.frames <= 45
    assert main(["info", str(done.path), "--json"]) == 0  # what a lab runs on its file
    info = json.loads(capsys.readouterr().out)
    assert info["complete"] and info["metadata"]["demotape.summary"]["ended"] == "complete"
    assert info["demos"] == 1 and info["recorded_s"] >= 0.9  # 30 ticks of 1/30 s, or longer on a loaded host
    meta = info["metadata"][SESSION_METADATA]
    backend = json.loads(meta["robot_backend"])
    assert meta["robot"] == "ur:ur5e" and backend["serial"] == fake.serial and backend["model"] == "UR5e"
    assert backend["camera"]["fourcc"] == "MJPG" and (meta["camera_width"], meta["camera_height"]) == ("64", "48")


def test_the_arm_moves_as_commanded_in_the_ee_frame(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur()
    msgs = messages(record(robot, tmp_path, PatternSource(), 40).path)
    poses = [m.pose for _, m in msgs[T.EE_POSE.name]]
    # The recorded pose is the fake arm's TCP by the UR5e DH kinematics.
    end = tcp_transform(fake.q, fake.tcp)
    last = poses[-1]
    assert np.allclose([last.position.x, last.position.y, last.position.z], end[:3, 3], atol=0.01)
    # speedL got the ee twist rotated into the base frame by the TCP orientation of that tick.
    first = poses[0]
    rot = matrix_from_quat_xyzw(
        np.array([first.orientation.x, first.orientation.y, first.orientation.z, first.orientation.w])
    )
    _, xd = fake.speedl_sent()[0]
    assert np.allclose(xd, np.concatenate([rot @ TWIST.linear, rot @ TWIST.angular]), atol=1e-6)
    # ... and the camera moved along its own +x (image right) in the base frame.
    p0 = np.array([first.position.x, first.position.y, first.position.z])
    p1 = np.array([last.position.x, last.position.y, last.position.z])
    along = rot.T @ (p1 - p0)
    assert along[0] > 0.02 and along[1] < -0.01  # vx > 0, vy < 0 commanded


def test_ur_pose_matches_the_sim_kinematics() -> None:
    # The fake integrates with the same UR5e DH table the sim's MuJoCo model is built from.
    sim = SimRobot()
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = sim.config.home_joints + rng.normal(0, 0.3, 6)
        sim.set_joints(q)
        assert np.allclose(tcp_transform(q, np.zeros(6))[:3, 3], sim.ee_position(), atol=1e-6)
        assert np.allclose(tcp_transform(q, np.zeros(6))[:3, :3], sim.ee_rotation(), atol=1e-6)
    sim.close()


def test_speeds_are_capped_and_nonfinite_becomes_zero(ur: Callable[..., tuple[UrRobot, FakeController]]) -> None:
    robot, _ = ur()
    robot.observe()
    fast = robot.command(Twist(1.0, 0.0, 0.0, 0.0, 0.0, 5.0))
    assert np.isclose(np.linalg.norm(fast.linear), 0.1) and np.isclose(np.linalg.norm(fast.angular), 0.5)
    assert robot.command(Twist(float("nan"), 0, 0, 0, 0, 0)) == Twist()


@pytest.mark.parametrize("fault", ["protective_stop", "emergency_stop", "connection_lost"])
def test_each_fault_stops_the_arm_within_one_tick_and_loses_nothing(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path, fault: str
) -> None:
    robot, fake = ur()
    injected: list[int] = []

    def inject() -> None:
        injected.append(time.time_ns())  # the session clock of this backend
        fake.inject(fault)

    done = record(robot, tmp_path, PatternSource({12: inject}), 30)
    msgs = messages(done.path)
    applied = twists(msgs, T.ROBOT_TWIST.name)
    assert len(applied) == 30 and all(len(msgs[t]) == 30 for t in PER_TICK)  # every tick, before and after
    # The tick whose source injected the fault (a stale tick asks no source, so count by time, not acts).
    stamps = np.array([t for t, _ in msgs[T.ROBOT_TWIST.name]])
    k = int(np.searchsorted(stamps, injected[0], side="right")) - 1
    # Zero from tick k on; before it the arm moved on every tick but those the loop stopped for a late frame
    # (a loaded host).
    assert np.all(applied[k:] == 0) and np.sum(np.abs(applied[:k]).sum(axis=1) == 0) <= done.stats.stale_ticks
    (event,) = [json.loads(m.data) for _, m in msgs[T.EVENTS.name]]
    assert event["kind"] == fault and "\n" not in event["message"]
    assert msgs[T.EVENTS.name][0][0] == stamps[k]  # recorded at the tick it stopped
    # Nothing moving reached the controller after the fault, and the session closed it cleanly.
    sent = fake.speedl_sent()
    assert len(sent) == k and sum(not any(xd) for _, xd in sent) <= done.stats.stale_ticks
    assert inspect_mcap(done.path)["complete"]
    robot.close()
    if fault != "connection_lost":
        assert fake.names()[-4:].count("stopScript") == 1 and "speedStop" in fake.names()[-5:]


def test_a_stalled_host_trips_the_watchdog_and_the_arm_stops(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur(watchdog_hz=5.0)

    stalled: list[int] = []

    def stall() -> None:
        stalled.append(time.time_ns())
        fake.latency_s = 0.5  # each command now takes longer than the 5 Hz watchdog allows

    done = record(robot, tmp_path, PatternSource({10: stall, 11: lambda: setattr(fake, "latency_s", 0.0)}), 20)
    assert fake.watchdog_tripped and not fake.program_running
    msgs = messages(done.path)
    kinds = [json.loads(m.data)["kind"] for _, m in msgs[T.EVENTS.name]]
    assert kinds == ["script_stopped"]
    stamps = np.array([t for t, _ in msgs[T.ROBOT_TWIST.name]])
    k = int(np.searchsorted(stamps, stalled[0], side="right")) - 1
    assert np.all(twists(msgs, T.ROBOT_TWIST.name)[k:] == 0)  # the stalled tick's own command came back refused


def test_interrupt_finishes_the_file_and_close_stops_the_arm(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur()

    def ctrl_c() -> None:
        raise KeyboardInterrupt

    with robot:
        done = record(robot, tmp_path, PatternSource({15: ctrl_c}), 30)
    assert done.stats.interrupted and done.stats.ticks == 15 + done.stats.stale_ticks  # a stale tick asks no source
    info = inspect_mcap(done.path)
    assert info["complete"] and info["metadata"]["demotape.summary"]["ended"] == "interrupted"
    assert fake.names()[-4:][:2] == ["speedStop", "stopScript"]
    assert np.allclose(fake.speed, 0)


def test_a_camera_that_stops_stops_the_arm(ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path) -> None:
    robot, fake = ur(frames=20)  # the file ends after 20 frames: a stalled camera
    done = record(robot, tmp_path, PatternSource(), 34)
    msgs = messages(done.path)
    # Each image is recorded once (a loaded machine may skip a frame: the loop takes the newest).
    assert 0 < done.frames == len(msgs[T.IMAGE.name]) <= 20 and done.stats.stale_ticks > 0
    stopped = np.abs(twists(msgs, T.ROBOT_TWIST.name)).sum(axis=1) == 0
    # The arm stopped exactly on the ticks whose newest frame was older than the loop's 0.2 s.
    images = np.array([t for t, _ in msgs[T.IMAGE.name]])
    ticks = np.array([t for t, _ in msgs[T.ROBOT_TWIST.name]])
    age = ticks - images[np.searchsorted(images, ticks, side="right") - 1]
    assert np.array_equal(stopped, age > 0.2e9) and stopped[-1] and not stopped[0]
    assert fake.speedl_sent()[-1][1] == [0.0] * 6


def test_camera_jpeg_is_recorded_unchanged(
    ur: Callable[..., tuple[UrRobot, FakeController]], video: Callable[..., Path], tmp_path: Path
) -> None:
    from .test_camera import avi_frames

    robot, _ = ur()
    done = record(robot, tmp_path, PatternSource(), 20)
    recorded = [bytes(m.data) for _, m in messages(done.path)[T.IMAGE.name]]
    chunks = avi_frames(video(300))
    # Each recorded image is one of the file's frames byte for byte, in order (a frame that came while the
    # loop was busy is skipped: the loop takes the newest).
    where = [chunks.index(jpeg) for jpeg in recorded]
    assert len(recorded) >= 10 and where == sorted(set(where))


def test_sigterm_finishes_the_file_and_stops_the_arm(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur()
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)  # as the CLI's main() installs it
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM))  # a supervisor stopping us mid-session
    try:
        with robot:
            done = record(robot, tmp_path, PatternSource({5: timer.start}), 90)
    finally:
        timer.cancel()
        signal.signal(signal.SIGTERM, previous)
    assert done.stats.interrupted and 5 < done.stats.ticks < 90
    assert inspect_mcap(done.path)["metadata"]["demotape.summary"]["ended"] == "interrupted"
    assert fake.names()[-4:][:2] == ["speedStop", "stopScript"] and not fake.program_running


def test_a_slow_link_within_the_watchdog_keeps_the_arm_moving(
    ur: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur()
    fake.latency_s = 0.02  # 20 ms per command (speedL and the kick): a slow network
    done = record(robot, tmp_path, PatternSource(), 20)
    assert T.EVENTS.name not in messages(done.path) and not fake.watchdog_tripped
    stopped = np.abs(twists(messages(done.path), T.ROBOT_TWIST.name)).sum(axis=1) == 0
    assert np.sum(stopped) == done.stats.stale_ticks < 10  # only a late frame (a loaded host) stops a tick


def test_without_ur_rtde_the_error_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "rtde_control", None)  # as if the wheel were not installed
    with pytest.raises(RobotError, match=r"pip install 'demotape\[ur\]'"):
        connect_rtde("192.168.1.102")


def test_a_read_that_raises_is_a_lost_connection(ur: Callable[..., tuple[UrRobot, FakeController]]) -> None:
    robot, _ = ur()

    def broken() -> list[float]:
        raise RuntimeError("RTDE receive: socket closed")

    robot.observe()
    robot.link.receive.getActualTCPPose = broken  # ur_rtde raises RuntimeError where the link is gone
    robot.observe()  # the last pose is kept
    assert robot.command(TWIST) == Twist()
    assert [e.kind for e in robot.poll_events()] == ["connection_lost"]
