"""The player's fixtures beyond the shared ones: sessions with the sensors beyond the wrist camera, recorded
through the real loop and writer by `tests/_sensors.py`'s `SensorSim` (real renders, a synthetic wrench and
gripper whose values are known)."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import pytest

from demotape.recorder.loop import LoopConfig
from demotape.recorder.plan import SessionPlan, task_workspace
from demotape.robot import ScriptedTeacher, SimConfig, TeacherSource, load_task
from demotape.robot.task.rig import CameraSpec, ToolSpec
from tests._sensors import SensorSim, record_sensor_session

# A camera on the flange beside the wrist camera, looking down along the tool, and a gripper on the flange.
HAND_CAMERA = CameraSpec("hand", "flange", (0.05, 0.0, 0.02), (0.0, 0.0, 0.3), width=64, height=48, rate_hz=10.0)
GRIPPER = ToolSpec("gripper", length=0.14, radius=0.01)


@pytest.fixture(scope="session")
def sensor_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20-second cup session (its first demo starts after the teacher's 5-20 s of repositioning) with the
    world-fixed `scene` camera, a 125 Hz synthetic wrench and a gripper."""
    return record_sensor_session(tmp_path_factory.mktemp("sensors"), seconds=20.0, camera_size=64)


def record_rig_session(
    out_dir: Path, cameras: tuple[CameraSpec, ...], tool: ToolSpec | None, seconds: float = 3.0, size: int = 64
) -> Path:
    """`record_sensor_session` with other cameras and a tool on the flange (its `tool` metadata)."""
    task = replace(load_task("cup"), cameras=cameras, tool=tool)
    workspace = task_workspace(task, None)
    config = SimConfig(camera_width=size, camera_height=size)
    with SensorSim(config, start_ns=time.time_ns(), task=task) as sim:
        teacher = ScriptedTeacher(sim, workspace, task.goal, task.teacher_config(), seed=0)
        plan = SessionPlan.new(out_dir, "teleop").for_sim(sim, workspace, 0)
        done = plan.run(sim, TeacherSource(teacher), workspace, LoopConfig(round(seconds * config.rate_hz)))
    return done.path


@pytest.fixture(scope="session")
def rig_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3-second session with a flange-mounted camera (`hand`) and a gripper tool, on top of the sensors."""
    return record_rig_session(tmp_path_factory.mktemp("rig"), (HAND_CAMERA,), GRIPPER)
