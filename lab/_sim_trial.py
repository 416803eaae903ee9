"""One closed-loop trial in the sim from a start pose, recorded as a deploy session (`demotape deploy`).

At 30 Hz of session clock: image -> policy -> t_network; t_final = t_network + t_safety, clamped to the
robot's speed limits; a non-finite policy output becomes zero twist (and is counted). Success is the
teacher's goal test held for its hold time, within the timeout. A trial whose camera has stood still away
from the goal for `DeployConfig.stall_s` ends there as a failure (lab/_stall.py: it could not have reached
the goal), unless someone may take over.
"""

from __future__ import annotations

import json
import math
import time
import uuid
import zlib
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from demotape.recorder import (
    SESSION_METADATA,
    LoopConfig,
    LoopStats,
    run_session,
    scene_json,
    session_filename,
    sim_cup,
    sim_session_metadata,
    task_workspace,
    topics,
)
from demotape.recorder.tick import TickObserver
from demotape.robot import (
    Command,
    CommandSource,
    GoalSpec,
    Observation,
    PolicySource,
    RobotError,
    SimConfig,
    SimRobot,
    Workspace,
    at_goal,
    goal_error,
)
from demotape.robot._geometry import rotvec_to_matrix
from demotape.robot.gamepad import InputDevice
from demotape.robot.goal import GoalError, _clean
from demotape.robot.takeover import TakeoverRule, TakeoverSource, TeacherTakeover
from demotape.robot.task import StartPose, Task
from demotape.robot.teacher import start_base

from ._policy import DeployedPolicy, deploy_task, policy_info
from ._stall import StallWatch
from .conditions import Condition
from .config import DeployConfig
from .errors import LabError


class TrialResult(NamedTuple):
    """One trial's outcome."""

    pose: str
    trial: int
    success: bool
    time_to_goal_s: float | None
    final_offset_m: float
    final_tilt_deg: float
    steps: int
    nonfinite_outputs: int
    stale_image_ticks: int
    loop_hz: float
    path: Path
    takeovers: int = 0
    takeover_s: float = 0.0
    condition: str | None = None  # the deployment condition's name (deploy --conditions), or None
    final_yaw_deg: float | None = None  # the camera x axis's angle from the goal's, where the goal fixes the yaw
    stalled_s: float | None = None  # when the stall rule ended the trial [s of session clock], or None


def _start_pose(sim: SimRobot, goal: GoalSpec, pose: StartPose, jitter: np.ndarray) -> tuple[Any, Any]:
    """The start position [m] and rotation of a pose: its offset from the goal and its tilt about the goal's
    x and y (the goal frame), its yaw about the optical axis, from the arm at home (sim) turned onto the view."""
    frame = goal.frame(sim.cup_position(), sim.cup_yaw())
    o = np.asarray(pose.offset, dtype=np.float64)
    position = goal.aim(sim.cup_position(), sim.cup_yaw()) + (o[0] * frame.u + o[1] * frame.v + o[2] * frame.up)
    position = position + jitter[:3]
    tx, ty = math.radians(pose.tilt[0] + jitter[3]), math.radians(pose.tilt[1] + jitter[4])
    tilt = _clean(tx * frame.u + ty * frame.v)
    yaw = _clean(frame.up * math.radians(pose.yaw + jitter[5]))
    base = start_base(goal, frame, sim.ee_rotation())
    return position, np.asarray(rotvec_to_matrix(tilt) @ rotvec_to_matrix(yaw) @ base)


def trial_jitter(seed: int, pose_name: str, trial: int) -> np.ndarray:
    """A trial's start noise: 1 cm on the position and 2 degrees on the tilts and the yaw (std), seeded by the
    deploy seed, the pose's name and the trial (crc32, not hash(): str hashes change per process)."""
    rng = np.random.default_rng(_trial_seed(seed, pose_name, trial))
    return np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 2.0, 3)])  # [m], [deg]


def _trial_seed(seed: int, pose_name: str, trial: int) -> list[int]:
    return [seed, zlib.crc32(pose_name.encode()), trial]


def unreachable_starts(
    task: Task, poses: list[StartPose], seed: int, trials: int, cup_xy: tuple[float, float] | None = None
) -> list[str]:
    """One line for each pose x trial of a deployment (seed `seed`) whose start, with that trial's noise, has
    no joint solution: checked before anything runs, so a study does not stop at its first deployment after
    its training. Solving is what the trial does first, without the render (a few ms each)."""
    lines = []
    for pose in poses:
        xy = cup_xy if pose.cup_xy is None else pose.cup_xy
        with SimRobot(SimConfig(camera_width=16, camera_height=16, cup_xy=xy), start_ns=0, task=task) as sim:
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


def _metadata(
    config: DeployConfig,
    sim: SimRobot,
    policy: DeployedPolicy,
    session_id: str,
    started: datetime,
    pose: StartPose,
    trial: int,
    workspace: Workspace,
    goal: GoalSpec,
) -> dict[str, str]:
    meta = sim_session_metadata("deploy", sim, session_id, started, config.seed, workspace, goal)
    meta.update(
        deploy_config=json.dumps(config.to_dict()),
        policy=json.dumps(policy_info(config, policy)),
        trial=json.dumps({"pose": pose.to_dict(), "trial": trial}),
    )
    if config.takeover == "teacher":
        meta["takeover"] = json.dumps({"by": "teacher", "rule": TakeoverRule().to_dict()})
    elif config.takeover is not None:
        meta["takeover"] = json.dumps({"by": "person", "device": config.takeover, "name": config.takeover_device})
    return meta


def _operator(
    config: DeployConfig,
    sim: SimRobot,
    workspace: Workspace,
    goal: GoalSpec,
    seed: list[int],
    device: InputDevice | None,
) -> CommandSource | None:
    if config.takeover is None:
        return None
    if config.takeover == "teacher":
        seed_int = int(np.random.default_rng(seed).integers(2**31))
        return TeacherTakeover(sim, workspace, goal, seed=seed_int)
    from demotape.robot.device_source import DeviceSource
    from demotape.robot.input_mapping import load_mapping

    try:
        mapping = load_mapping(config.takeover, config.takeover_map)
    except RobotError as err:
        raise LabError(str(err)) from err
    return DeviceSource(device, mapping)


def run_trial(
    config: DeployConfig,
    policy: DeployedPolicy,
    pose: StartPose,
    trial: int,
    device: InputDevice | None = None,
    observer: TickObserver | None = None,
    condition: Condition | None = None,
) -> TrialResult:
    """One closed-loop trial from a start pose; records it as a deploy session and returns its outcome.

    Args:
        device: the person's input device when `config.takeover` names one (opened once for all trials).
        observer: a live view of the trial (a TickWriter observer).
        condition: the scene change the trial runs under (its camera noise seeded by the trial), or None.
    """
    task = deploy_task(config, policy)
    goal = task.goal
    try:
        workspace = task_workspace(task, config.workspace)
    except RobotError as err:
        raise LabError(str(err)) from err
    hold_ticks = math.ceil(goal.hold_s * 30.0)
    timeout_s = config.timeout_s if config.timeout_s is not None else goal.time_limit_s
    trial_seed = _trial_seed(config.seed, pose.name, trial)
    jitter = trial_jitter(config.seed, pose.name, trial)
    started = datetime.now(UTC)
    session_id = uuid.uuid4().hex
    with SimRobot(
        SimConfig(
            camera_width=config.camera_size,
            camera_height=config.camera_size,
            cup_xy=config.cup_xy if pose.cup_xy is None else pose.cup_xy,
        ),
        start_ns=time.time_ns(),
        task=task,
        scene_slots=None if condition is None else len(condition.scene.distractors),
    ) as sim:
        if condition is not None:  # its own stream: the trial's other draws stay as without conditions
            noise_seed = int(np.random.default_rng([*trial_seed, 0x5CE7E]).integers(2**31))
            sim.apply_scene(replace(condition.scene, seed=noise_seed))
        target, rotation = _start_pose(sim, goal, pose, jitter)
        try:
            sim.set_joints(sim.solve_ik(target, rotation))
        except RobotError as err:
            raise LabError(f"start pose {pose.name}: {err}") from None
        path = config.out_dir / session_filename("deploy", started, session_id)
        meta = {SESSION_METADATA: _metadata(config, sim, policy, session_id, started, pose, trial, workspace, goal)}
        if condition is not None:
            meta[SESSION_METADATA]["condition"] = json.dumps(condition.to_dict())
        shown = sim.scene  # a varied scene (a condition, a task with [variation]) is recorded on /scene
        cup = sim_cup(sim)
        policy_source = PolicySource(policy)
        operator = _operator(config, sim, workspace, goal, trial_seed, device)
        source = policy_source if operator is None else TakeoverSource(policy_source, operator)
        held = 0
        stall = None  # the rule is off while someone may take over: a person moves the arm on
        if config.stall_s is not None and operator is None:
            stall = StallWatch(round(config.stall_s * sim.rate_hz))
        stalled = False

        def at_goal_held(obs: Observation, command: Command) -> bool:
            """True ends the trial: the goal held (a success) or, with the stall rule, the camera at rest away
            from the goal (`stalled`, a failure)."""
            nonlocal held, stalled
            there = at_goal(obs.ee_pose, sim.cup_position(), goal, sim.cup_yaw())
            held = held + 1 if there else 0
            if held >= hold_ticks:
                return True
            if stall is not None:
                if there:
                    stall.clear()
                elif stall.still(obs.ee_pose):
                    stalled = True
            return stalled

        def judged(stats: LoopStats) -> tuple[bool, float | None, float | None, GoalError]:
            """The trial's verdict, one rule for the session's summary and the result: success, time to the
            goal, seconds until it stalled, and the final goal error."""
            final = goal_error(sim.ee_pose(), sim.cup_position(), goal, sim.cup_yaw())
            success = stats.stopped_by_until and not stalled
            seconds = stats.ticks / sim.rate_hz
            return success, seconds if success else None, seconds if stalled else None, final

        def outcome(stats: LoopStats) -> dict[str, str]:
            success, ttg, stalled_s, final = judged(stats)
            return {
                "outcome": json.dumps(
                    {
                        "success": success,
                        "time_to_goal_s": ttg,
                        "final_offset_m": final.offset_m,
                        "final_height_m": final.height_m,
                        "final_tilt_deg": final.tilt_deg,
                        "final_yaw_deg": final.yaw_deg,
                        "nonfinite_policy_outputs": policy_source.nonfinite,
                        "takeovers": stats.takeovers,
                        "takeover_s": stats.takeover_ticks / sim.rate_hz,
                        "stale_image_ticks": stats.stale_ticks,
                        **({"stalled_s": stalled_s} if stalled_s is not None else {}),
                        "pose": pose.name,
                        "trial": trial,
                        **({} if condition is None else {"condition": condition.name}),
                    }
                )
            }

        loop = LoopConfig(
            round(timeout_s * sim.rate_hz),
            realtime=config.paced,
            max_image_age_s=config.max_image_age_s,
            intervention=True,
            frames_as_recorded=True,  # the policy sees what the trainer learned from: the recorded JPEG
        )
        done = run_session(
            sim,
            source,
            workspace,
            path,
            (*topics.DEPLOY_TOPICS, topics.CUP_POSE, *((topics.SCENE,) if shown is not None else ())),
            meta,
            loop,
            attachments=[("world.xml", "application/xml", sim.mjcf.encode())],
            cup=lambda: cup,
            until=at_goal_held,
            summary=outcome,
            observer=observer,
            scene=None if shown is None else scene_json(lambda: shown),
        )
        if done.stats.interrupted:
            raise KeyboardInterrupt
        stats = done.stats
        success, ttg, stalled_s, final = judged(stats)
    return TrialResult(
        pose=pose.name,
        trial=trial,
        success=success,
        time_to_goal_s=ttg,
        final_offset_m=final.offset_m,
        final_tilt_deg=final.tilt_deg,
        steps=stats.ticks,
        nonfinite_outputs=policy_source.nonfinite,
        stale_image_ticks=stats.stale_ticks,
        loop_hz=stats.loop_hz,
        path=path,
        takeovers=stats.takeovers,
        takeover_s=stats.takeover_ticks / sim.rate_hz,
        condition=None if condition is None else condition.name,
        final_yaw_deg=final.yaw_deg if goal.yaw_matters else None,
        stalled_s=stalled_s,
    )
