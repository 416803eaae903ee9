"""One closed-loop trial in the sim from a start pose, recorded as a deploy session (`demotape deploy`).

At 30 Hz of session clock: image -> policy -> t_network; t_final = t_network + t_safety, clamped to the
robot's speed limits; a non-finite policy output becomes zero twist (and is counted). Success is the
teacher's goal test held for its hold time, within the timeout. A trial whose camera has stood still away
from the goal for `DeployConfig.stall_s` ends there as a failure (lab/stall.py: it could not have reached
the goal), unless someone may take over. lab/_judge.py judges each tick and gives the verdict; the session
is assembled by the recorder's `SessionPlan`. A task with `[[stage]]`s is judged on the world's state as each
tick is imaged (`StageJudge`): every stage's goal held in order, each within its time limit.
"""

from __future__ import annotations

import json
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from demotape.recorder import LoopConfig, LoopStats, SessionPlan, task_workspace
from demotape.recorder.stage_events import StageAnnouncer
from demotape.recorder.tick import TickObserver
from demotape.robot import (
    Command,
    CommandSource,
    Event,
    GoalSpec,
    Observation,
    PolicySource,
    RobotError,
    SimConfig,
    SimRobot,
    Workspace,
    goal_error,
)
from demotape.robot.devices.gamepad import InputDevice
from demotape.robot.geometry import rotvec_to_matrix
from demotape.robot.takeover import TakeoverRule, TakeoverSource, TeacherTakeover
from demotape.robot.task.goal import GoalError, _clean
from demotape.robot.task.spec import StartPose, Task
from demotape.robot.task.world import WorldState
from demotape.robot.teacher import start_base

from ._judge import StageJudge, StageOutcome, TrialJudge
from ._policy import DeployedPolicy, deploy_task, policy_info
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
    stages: tuple[StageOutcome, ...] | None = None  # a staged task's stages, in order; None without stages
    stopped_at: str | None = None  # the stage a failed trial of a staged task stopped at
    stopped_by: str | None = None  # and why: "time_limit" (the stage's), "stall" or "timeout" (the trial's)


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
    rng = np.random.default_rng(_trial_seed(seed, pose_name, trial))
    return np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 2.0, 3)])  # [m], [deg]


def _trial_seed(seed: int, pose_name: str, trial: int) -> list[int]:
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


def _metadata(
    config: DeployConfig, policy: DeployedPolicy, pose: StartPose, trial: int, condition: Condition | None
) -> dict[str, str]:
    """A deploy session's own `demotape.session` keys: its config, policy, trial, who may take over, condition."""
    meta = {
        "deploy_config": json.dumps(config.to_dict()),
        "policy": json.dumps(policy_info(config, policy)),
        "trial": json.dumps({"pose": pose.to_dict(), "trial": trial}),
    }
    if config.takeover == "teacher":
        meta["takeover"] = json.dumps({"by": "teacher", "rule": TakeoverRule().to_dict()})
    elif config.takeover is not None:
        meta["takeover"] = json.dumps({"by": "person", "device": config.takeover, "name": config.takeover_device})
    if condition is not None:
        meta["condition"] = json.dumps(condition.to_dict())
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
        refuse_teacher_takeover(sim.task)
        seed_int = int(np.random.default_rng(seed).integers(2**31))
        return TeacherTakeover(sim, workspace, goal, seed=seed_int)
    from demotape.robot.devices.input_mapping import load_mapping
    from demotape.robot.devices.source import DeviceSource

    try:
        mapping = load_mapping(config.takeover, config.takeover_map)
    except RobotError as err:
        raise LabError(str(err)) from err
    return DeviceSource(device, mapping)


def refuse_teacher_takeover(task: Task) -> None:
    """Raises LabError for a staged task: the scripted teacher's takeover servos the `[goal]` view only.

    Raises:
        LabError: `task` has `[[stage]]`s.
    """
    if task.stages:
        raise LabError(
            f"--takeover teacher (and DAgger) cannot serve task {task.name!r}: the scripted teacher takes over "
            "towards the [goal] view only, not its [[stage]]s; deploy it without --takeover, or with a person's "
            "gamepad or spacemouse"
        )


class _Watched:
    """A trial's command source, passed through, that judges the world's state as each tick is imaged (before
    the source acts and the arm moves): `StageJudge` on a staged trial, as the recorder's stage events track a
    demo, and the trial's stage changes said on /events as a recorded demo's are (`StageAnnouncer`: in the
    tick they happen, where a person reads them in Rerun beside the frames). A stale tick (the source not
    asked) is judged on the world after it."""

    def __init__(self, source: CommandSource, sim: SimRobot, judge: StageJudge) -> None:
        self._source, self._sim, self.judge = source, sim, judge
        self._verdict: bool | None = None
        self._announcer = StageAnnouncer()

    def act(self, obs: Observation) -> Command:
        """The source's command; the world judged first, as imaged."""
        self._verdict = self._judge(self._sim.now_ns(), self._sim.world_state())
        return self._source.act(obs)

    def poll_events(self) -> list[Event]:
        """The source's own events (a takeover's), then the trial's stage changes."""
        poll = getattr(self._source, "poll_events", None)
        return [*(poll() if poll is not None else ()), *self._announcer.take()]

    def done(self) -> bool:
        """This tick's verdict (the loop's `until`); True ends the trial."""
        verdict, self._verdict = self._verdict, None
        return self._judge(self._sim.now_ns(), self._sim.world_state()) if verdict is None else verdict

    def _judge(self, stamp_ns: int, world: WorldState) -> bool:
        tracker = self.judge.tracker
        before = tracker.current
        ended = self.judge.done(stamp_ns, world)
        self._announcer.updated(tracker, before)
        if ended and self.judge.stalled:
            self._announcer.stopped(tracker)
        return ended


def _judging(
    task: Task, sim: SimRobot, source: CommandSource, stall_s: float | None
) -> tuple[TrialJudge | StageJudge, CommandSource, Callable[[Observation, Command], bool]]:
    """A trial's judge, the source its loop runs and the loop's `until`: the camera's goal test on each tick's
    pose, or for a staged task its stages on the world as each tick is imaged (the source `_Watched`)."""
    if task.stages:
        staged = StageJudge(task, sim.rate_hz, stall_s)
        watched = _Watched(source, sim, staged)
        return staged, watched, lambda _obs, _command: watched.done()
    judge = TrialJudge.in_sim(sim, task.goal, stall_s)
    return judge, source, lambda obs, _command: judge.done(obs.ee_pose)


def _set_up(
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


def _loop(config: DeployConfig, goal: GoalSpec, rate_hz: float) -> LoopConfig:
    """A trial's loop: until its timeout (the task's time limit unless the config says), as `config` paces it."""
    timeout_s = config.timeout_s if config.timeout_s is not None else goal.time_limit_s
    return LoopConfig(
        round(timeout_s * rate_hz),
        realtime=config.paced,
        max_image_age_s=config.max_image_age_s,
        intervention=True,
        frames_as_recorded=True,  # the policy sees what the trainer learned from: the recorded JPEG
    )


class _Report:
    """What a trial reports, one rule for its session's summary and its result: the judge's verdict, the final
    goal error, the policy's non-finite outputs and the loop's counts."""

    def __init__(
        self,
        sim: SimRobot,
        judge: TrialJudge | StageJudge,
        policy: PolicySource,
        pose: StartPose,
        trial: int,
        condition: Condition | None,
    ) -> None:
        self.sim, self.judge, self.policy = sim, judge, policy
        self.pose, self.trial, self.condition = pose, trial, condition

    def _final(self) -> GoalError:
        sim = self.sim
        return goal_error(sim.ee_pose(), sim.target_position(), sim.task.goal, sim.target_yaw())

    def summary(self, stats: LoopStats) -> dict[str, str]:
        """The session summary's `outcome` (JSON)."""
        verdict, final = self.judge.verdict(stats), self._final()
        outcome = {
            "success": verdict.success,
            "time_to_goal_s": verdict.time_to_goal_s,
            "final_offset_m": final.offset_m,
            "final_height_m": final.height_m,
            "final_tilt_deg": final.tilt_deg,
            "final_yaw_deg": final.yaw_deg,
            "nonfinite_policy_outputs": self.policy.nonfinite,
            "takeovers": stats.takeovers,
            "takeover_s": stats.takeover_ticks / self.sim.rate_hz,
            "stale_image_ticks": stats.stale_ticks,
            **({"stalled_s": verdict.stalled_s} if verdict.stalled_s is not None else {}),
            "pose": self.pose.name,
            "trial": self.trial,
            **({} if self.condition is None else {"condition": self.condition.name}),
            **self._stages(),
        }
        return {"outcome": json.dumps(outcome)}

    def _stages(self) -> dict[str, Any]:
        """A staged trial's stages and where it stopped, as its outcome and report hold them (nothing without
        stages: such outcomes read as before them)."""
        judge = self.judge
        if not isinstance(judge, StageJudge):
            return {}
        out: dict[str, Any] = {"stages": [s._asdict() for s in judge.stages()]}
        if judge.stopped_at is not None:
            out.update(stopped_at=judge.stopped_at, stopped_by=judge.stopped_by)
        return out

    def result(self, stats: LoopStats, path: Path) -> TrialResult:
        """The trial's result, for the deployment's report."""
        verdict, final = self.judge.verdict(stats), self._final()
        return TrialResult(
            pose=self.pose.name,
            trial=self.trial,
            success=verdict.success,
            time_to_goal_s=verdict.time_to_goal_s,
            final_offset_m=final.offset_m,
            final_tilt_deg=final.tilt_deg,
            steps=stats.ticks,
            nonfinite_outputs=self.policy.nonfinite,
            stale_image_ticks=stats.stale_ticks,
            loop_hz=stats.loop_hz,
            path=path,
            takeovers=stats.takeovers,
            takeover_s=stats.takeover_ticks / self.sim.rate_hz,
            condition=None if self.condition is None else self.condition.name,
            final_yaw_deg=final.yaw_deg if self.sim.task.goal.yaw_matters else None,
            stalled_s=verdict.stalled_s,
            **self._result_stages(),
        )

    def _result_stages(self) -> dict[str, Any]:
        judge = self.judge
        if not isinstance(judge, StageJudge):
            return {}
        return {"stages": judge.stages(), "stopped_at": judge.stopped_at, "stopped_by": judge.stopped_by}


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
    try:
        workspace = task_workspace(task, config.workspace)
    except RobotError as err:
        raise LabError(str(err)) from err
    trial_seed = _trial_seed(config.seed, pose.name, trial)
    jitter = trial_jitter(config.seed, pose.name, trial)
    plan = SessionPlan.new(config.out_dir, "deploy")
    sim_config = SimConfig(
        camera_width=config.camera_size,
        camera_height=config.camera_size,
        target_xy=config.target_xy if pose.target_xy is None else pose.target_xy,
    )
    slots = None if condition is None else len(condition.scene.distractors)
    with SimRobot(sim_config, start_ns=time.time_ns(), task=task, scene_slots=slots) as sim:
        _set_up(sim, task.goal, pose, jitter, trial_seed, condition)
        policy_source = PolicySource(policy)
        operator = _operator(config, sim, workspace, task.goal, trial_seed, device)
        source = policy_source if operator is None else TakeoverSource(policy_source, operator)
        # The stall rule is off while someone may take over: a person moves the arm on.
        judge, source, until = _judging(task, sim, source, config.stall_s if operator is None else None)
        report = _Report(sim, judge, policy_source, pose, trial, condition)
        keys = _metadata(config, policy, pose, trial, condition)
        plan = plan.for_sim(sim, workspace, config.seed).with_metadata(**keys)
        done = plan.run(
            sim,
            source,
            workspace,
            _loop(config, task.goal, sim.rate_hz),
            until=until,
            summary=report.summary,
            observer=observer,
        )
        if done.stats.interrupted:
            raise KeyboardInterrupt
        return report.result(done.stats, done.path)
