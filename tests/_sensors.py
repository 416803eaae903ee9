"""A session with every sensor beyond the wrist camera, whose values are known: the readers' fixture.

`record_sensor_session` records the scripted teacher in the cup scene through the real loop and writer, with a
second camera (`scene`, fixed in the world, real renders at 15 Hz) and, on top of the sim, a wrist wrench and a
gripper whose values are functions of time (`wrench_at`, `opening_at`): a reader's output can be checked value
for value. The dynamic world's own sensors (robot/sim) are tested against physics elsewhere.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

from demotape.recorder.loop import LoopConfig
from demotape.recorder.plan import SessionPlan, task_workspace
from demotape.robot import Observation, ScriptedTeacher, SimConfig, SimRobot, TeacherSource, load_task
from demotape.robot.task.rig import CameraSpec, WrenchSpec
from demotape.robot.types import Wrench, WrenchSample

SCENE_CAMERA = CameraSpec("scene", "world", (1.1, 0.0, 0.6), (0.45, 0.0, 0.05), width=96, height=72, rate_hz=15.0)
WRENCH_HZ = 125.0


def wrench_at(t_s: float) -> Wrench:
    """The synthetic wrench at `t_s` seconds into the session [N, N m]."""
    return Wrench(math.sin(t_s), 2.0 * math.cos(t_s), -5.0 + 0.1 * t_s, 0.01 * t_s, 0.0, -0.02)


def opening_at(t_s: float) -> float:
    """The synthetic gripper opening at `t_s` seconds [m]."""
    return 0.04 + 0.03 * math.sin(0.5 * t_s)


class SensorSim(SimRobot):
    """The sim with a synthetic wrist wrench (125 Hz, stamped per sample) and gripper on top of its cameras."""

    has_wrench = True
    has_gripper = True
    wrench_spec = WrenchSpec()

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._next_sample = 0  # the next wrench sample's index, at sample k's time k / WRENCH_HZ
        self.grips: list[float] = []

    def grip(self, command: float) -> None:
        self.grips.append(command)

    def observe(self) -> Observation:
        obs = super().observe()
        start, now = self._start_ns, obs.stamp_ns
        samples = []
        while (t_ns := start + round(self._next_sample * 1e9 / WRENCH_HZ)) <= now:
            samples.append(WrenchSample(t_ns, wrench_at((t_ns - start) / 1e9)))
            self._next_sample += 1
        return replace(obs, wrench=tuple(samples), gripper=opening_at((now - start) / 1e9))


def record_sensor_session(out_dir: Path, seconds: float = 8.0, camera_size: int = 64, seed: int = 0) -> Path:
    """Records a `SensorSim` session of the cup task with the `scene` camera; returns its path."""
    task = replace(load_task("cup"), cameras=(SCENE_CAMERA,))
    workspace = task_workspace(task, None)
    plan = SessionPlan.new(out_dir, "teleop")
    config = SimConfig(camera_width=camera_size, camera_height=camera_size)
    with SensorSim(config, start_ns=time.time_ns(), task=task) as sim:
        teacher = ScriptedTeacher(sim, workspace, task.goal, task.teacher_config(), seed=seed)
        plan = plan.for_sim(sim, workspace, seed)
        done = plan.run(sim, TeacherSource(teacher), workspace, LoopConfig(round(seconds * config.rate_hz)))
    return done.path
