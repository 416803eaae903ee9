"""The sensor topics of format version 2 (docs/format.md, "Sensors beyond the wrist camera"): what the recorder
writes, read back by the independent mcap + mcap-ros2-support decoders, and the force limit in the loop."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest

from demotape.recorder.loop import LoopConfig
from demotape.recorder.read import read_session
from demotape.recorder.session_run import run_session
from demotape.recorder.topics import SESSION_METADATA, TELEOP_TOPICS, WRENCH
from demotape.robot import Command, JointState, Observation, Pose, Twist, load_workspace
from demotape.robot.safety import ForceLimit
from demotape.robot.types import Wrench, WrenchSample
from tests._mcap import read_topics
from tests._sensors import SCENE_CAMERA, WRENCH_HZ, opening_at, record_sensor_session, wrench_at


@pytest.fixture(scope="module")
def sensor_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_sensor_session(tmp_path_factory.mktemp("sensors"), seconds=4.0)


def _stamp_ns(msg: object) -> int:
    h = msg.header.stamp  # type: ignore[attr-defined]
    return int(h.sec) * 1_000_000_000 + int(h.nanosec)


def test_each_wrench_sample_is_one_message_at_its_own_stamp(sensor_session: Path) -> None:
    messages = read_topics(sensor_session)
    wrench = messages[WRENCH.name]
    start = _stamp_ns(messages["/camera/image/compressed"][0][1])
    stamps = np.array([log for log, _ in wrench])
    assert [_stamp_ns(m) for _, m in wrench] == stamps.tolist()
    # 125 Hz on the session clock up to the last tick's observation (tick 119 of 120): sample k at k / 125 s,
    # none skipped or repeated
    assert len(stamps) == math.floor(119 / 30 * WRENCH_HZ) + 1
    assert np.array_equal(stamps - start, np.round(np.arange(len(stamps)) * 1e9 / WRENCH_HZ).astype(np.int64))
    for log, msg in wrench[::37]:
        want = wrench_at((log - start) / 1e9)
        got = (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z)
        assert (*got, msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z) == tuple(want)
        assert msg.header.frame_id == "tool0"


def test_a_second_camera_records_its_frames_and_intrinsics_at_its_rate(sensor_session: Path) -> None:
    messages = read_topics(sensor_session)
    images, infos = messages["/camera/scene/image/compressed"], messages["/camera/scene/camera_info"]
    wrist = messages["/camera/image/compressed"]
    assert len(images) == len(infos) == len(wrist) // 2  # 15 Hz beside the wrist camera's 30
    assert [log for log, _ in images] == [log for log, _ in infos] == [log for log, _ in wrist[::2]]
    info = infos[0][1]
    assert (info.width, info.height, info.header.frame_id) == (96, 72, "scene_optical")
    fx, fy, cx, cy = SCENE_CAMERA.intrinsics()
    assert list(info.k) == [fx, 0, cx, 0, fy, cy, 0, 0, 1]
    assert images[0][1].format == "jpeg" and bytes(images[0][1].data[:2]) == b"\xff\xd8"


def test_the_gripper_is_recorded_each_tick(sensor_session: Path) -> None:
    messages = read_topics(sensor_session)
    wrist = messages["/camera/image/compressed"]
    start = wrist[0][0]
    state, command = messages["/gripper/state"], messages["/gripper/command"]
    assert len(state) == len(command) == len(wrist)
    assert all(m.data == 0.0 for _, m in command)  # the teacher leaves the gripper open
    for log, msg in state[::11]:
        assert list(msg.name) == ["gripper"] and msg.position[0] == opening_at((log - start) / 1e9)


def test_the_metadata_names_the_sensors_and_the_registry_reads_them(sensor_session: Path) -> None:
    rec = read_session(sensor_session)
    meta = rec.metadata
    assert rec.session["format_version"] == "2"
    (camera,) = meta["cameras"]
    assert camera["name"] == "scene" and camera["topic"] == "/camera/scene/image/compressed"
    assert np.allclose(camera["optical_quat_xyzw"], SCENE_CAMERA.optical_quat_xyzw())
    assert meta["wrench"]["frame_id"] == "tool0" and meta["wrench"]["rate_hz"] == 125.0
    # read_session decodes the named camera's topics too, without being told of them
    assert len(rec.topics["/camera/scene/image/compressed"]) == len(rec.topics["/camera/scene/camera_info"]) > 0
    assert rec.topics[WRENCH.name].values.shape[1] == 6


# -- the force limit in the loop ------------------------------------------------------------------------


@dataclass
class _Pressing:
    """A robot without MuJoCo whose wrist sensor reads `force_at(tick)` along -z (4 samples a tick)."""

    force_at: Callable[[int], float]
    rate_hz: float = 30.0
    joint_names: tuple[str, ...] = ("a", "b", "c", "d", "e", "f")
    has_wrench: bool = True
    applied: list[Twist] = field(default_factory=list)
    tick: int = 0

    def now_ns(self) -> int:
        return 1_000_000_000 + round(self.tick * 1e9 / self.rate_hz)

    def observe(self) -> Observation:
        t = self.now_ns()
        samples = tuple(
            WrenchSample(t - (3 - i) * 8_000_000, Wrench(0, 0, -self.force_at(self.tick))) for i in range(4)
        )
        return Observation(
            t, np.zeros((16, 16, 3), np.uint8), Pose(0.45, 0, 0.3, 1, 0, 0, 0), JointState((), (), ()), wrench=samples
        )

    def command(self, twist: Twist) -> Twist:
        self.applied.append(twist)
        self.tick += 1
        return twist

    def close(self) -> None:
        pass


class _Down:
    def act(self, obs: Observation) -> Command:
        return Command(teleop=Twist(0, 0, 0.1), recording=True)


def test_over_the_force_limit_the_applied_twist_is_the_retreat_and_each_retreat_is_logged(tmp_path: Path) -> None:
    limit = ForceLimit(max_force=20.0, max_torque=5.0, retreat_speed=0.04)
    workspace = replace(load_workspace(), force=limit)
    over = {5, 6, 7, 12}  # two retreats: ticks 5-7 and tick 12
    robot = _Pressing(lambda k: 35.0 if k in over else 10.0)
    path = tmp_path / "press.mcap"
    run_session(robot, _Down(), workspace, path, (*TELEOP_TOPICS, WRENCH), {SESSION_METADATA: {}}, LoopConfig(16))
    # The pose is inside the default workspace, so the safety term is zero and the retreat is applied alone:
    # along the measured force (the world pushes the tool along tool0's -z: the retreat moves it that way).
    for k, twist in enumerate(robot.applied):
        want = Twist(0, 0, -0.04) if k in over else Twist(0, 0, 0.1)
        assert np.allclose(twist, want), (k, twist)
    rec = read_session(path)
    events = [p for p in rec.topics["/events"].payloads if "force_limit" in p]
    assert len(events) == 2 and "35.0 N" in events[0]
    applied = rec.topics["/robot/twist"].values
    assert np.allclose(applied[5], [0, 0, -0.04, 0, 0, 0]) and np.allclose(
        rec.topics["/safety/twist"].values[5, 2], -0.04
    )
    assert np.allclose(rec.topics["/teleop/twist"].values[5, 2], 0.1)  # the command as given
    assert len(rec.topics[WRENCH.name]) == 16 * 4


def test_a_force_limit_is_stored_with_the_workspace_and_read_back() -> None:
    from demotape.robot import Workspace

    ws = replace(load_workspace(), force=ForceLimit(25.0, 4.0))
    assert Workspace.from_dict(ws.to_dict()) == ws
    assert "force" not in load_workspace().to_dict()  # a workspace without one keeps its stored layout
    with pytest.raises(Exception, match="max_force"):
        ForceLimit(max_force=-1.0)
