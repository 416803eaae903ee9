"""Where a sim trial starts: its start pose with the trial's noise, seeded by (deploy seed, pose, trial), and the
check that every start of a deployment has a joint solution before anything runs. `demotape deploy` and the
Gymnasium env (lab/gym) start their trials here, so episode k of seed s starts where deploy's trial k does.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import replace
from typing import Any

import numpy as np

from demotape.robot import GoalSpec, RobotError, SimConfig, SimRobot
from demotape.robot.geometry import rotvec_to_matrix
from demotape.robot.task.goal import _clean
from demotape.robot.task.spec import StartPose, Task
from demotape.robot.teacher import start_base

from .conditions import Condition
from .errors import LabError


def _start_pose(sim: SimRobot, goal: GoalSpec, pose: StartPose, jitter: np.ndarray) -> tuple[Any, Any]:
    """The start position [m] and rotation of a pose: its offset from the goal and its tilt about the goal's
    x and y (the goal frame), its yaw about the optical axis, from the arm at home (sim) turned onto the view."""
    frame = goal.frame(sim.target_position(), sim.target_yaw())
    o = np.asarray(pose.offset, dtype=np.float64)
    position = goal.aim(sim.target_position(), sim.target_yaw()) + (o[0] * frame.u + o[1] * frame.v + o[2] * frame.up)
    position = position + jitter[:3]
    tx, ty = math.radians(pose.tilt[0] + jitter[3]), math.radians(pose.tilt[1] + jitter[4])
    tilt = _clean(tx * frame.u + ty * frame.v)
    yaw = _clean(frame.up * math.radians(pose.yaw + jitter[5]))
    base = start_base(goal, frame, sim.ee_rotation())
    return position, np.asarray(rotvec_to_matrix(tilt) @ rotvec_to_matrix(yaw) @ base)


def trial_jitter(seed: int, pose_name: str, trial: int) -> np.ndarray:
    """A trial's start noise: 1 cm on the position and 2 degrees on the tilts and the yaw (std), seeded by the
    deploy seed, the pose's name and the trial (crc32, not hash(): str hashes change per process)."""
    rng = np.random.default_rng(trial_seed(seed, pose_name, trial))
    return np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 2.0, 3)])  # [m], [deg]


def trial_seed(seed: int, pose_name: str, trial: int) -> list[int]:
    return [seed, zlib.crc32(pose_name.encode()), trial]


def unreachable_starts(
    task: Task, poses: list[StartPose], seed: int, trials: int, target_xy: tuple[float, float] | None = None
) -> list[str]:
    """One line for each pose x trial of a deployment (seed `seed`) whose start, with that trial's noise, has
    no joint solution: checked before anything runs, so a study does not stop at its first deployment after
    its training. Solving is what the trial does first, without the render (a few ms each)."""
    lines = []
    for pose in poses:
        xy = target_xy if pose.target_xy is None else pose.target_xy
        with SimRobot(SimConfig(camera_width=16, camera_height=16, target_xy=xy), start_ns=0, task=task) as sim:
            for trial in range(trials):
                target, rotation = _start_pose(sim, task.goal, pose, trial_jitter(seed, pose.name, trial))
                try:
                    sim.solve_ik(target, rotation)
                except RobotError as err:
                    lines.append(f"start pose {pose.name}, trial {trial} (deploy seed {seed}): {err}")
    return lines


def refuse_unreachable(lines: list[str]) -> None:
    """Raises LabError naming the first unreachable start (and how many more) when `lines` has any.

    Raises:
        LabError: some start has no joint solution.
    """
    if lines:
        more = f" (and {len(lines) - 1} more)" if len(lines) > 1 else ""
        raise LabError(
            f"{lines[0]}{more}; nothing was run: move the pose's offset nearer the goal or its tilt and yaw "
            "nearer zero (the task's [[poses.*]], docs/tasks.md)"
        )


def set_up(
    sim: SimRobot,
    goal: GoalSpec,
    pose: StartPose,
    jitter: np.ndarray,
    trial_seed: list[int],
    condition: Condition | None,
) -> None:
    """Shows the condition's scene (its camera noise seeded by the trial) and puts the arm at the trial's start:
    the pose with the trial's noise (`trial_jitter`)."""
    if condition is not None:  # its own stream: the trial's other draws stay as without conditions
        noise_seed = int(np.random.default_rng([*trial_seed, 0x5CE7E]).integers(2**31))
        sim.apply_scene(replace(condition.scene, seed=noise_seed))
    target, rotation = _start_pose(sim, goal, pose, jitter)
    try:
        sim.set_joints(sim.solve_ik(target, rotation))
    except RobotError as err:
        raise LabError(f"start pose {pose.name}: {err}") from None
