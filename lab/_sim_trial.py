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
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple, Protocol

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
from demotape.robot.takeover import TakeoverRule, TakeoverSource, TeacherTakeover
from demotape.robot.task.goal import GoalError
from demotape.robot.task.spec import StartPose, Task
from demotape.robot.task.world import WorldState

from ._judge import StageJudge, StageOutcome, TrialJudge
from ._policy import DeployedPolicy, deploy_task, policy_info, trial_policy
from ._trial_start import (  # noqa: F401 (_start_pose: the tests' and tools' way in)
    _start_pose,
    refuse_unreachable,
    set_up,
    trial_jitter,
    trial_seed,
    unreachable_starts,
)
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
    path: Path | None  # the trial's session; None: a Gymnasium episode not recorded (lab/gym)
    takeovers: int = 0
    takeover_s: float = 0.0
    condition: str | None = None  # the deployment condition's name (deploy --conditions), or None
    final_yaw_deg: float | None = None  # the camera x axis's angle from the goal's, where the goal fixes the yaw
    stalled_s: float | None = None  # when the stall rule ended the trial [s of session clock], or None
    stages: tuple[StageOutcome, ...] | None = None  # a staged task's stages, in order; None without stages
    stopped_at: str | None = None  # the stage a failed trial of a staged task stopped at
    stopped_by: str | None = None  # and why: "time_limit" (the stage's), "stall" or "timeout" (the trial's)


def _metadata(config: DeployConfig, policy: DeployedPolicy) -> dict[str, str]:
    """A deploy session's own `demotape.session` keys: its config, policy and who may take over (its trial and
    condition: `trial_keys`, which every trial's session has)."""
    meta = {
        "deploy_config": json.dumps(config.to_dict()),
        "policy": json.dumps(policy_info(config, policy)),
    }
    if config.takeover == "teacher":
        meta["takeover"] = json.dumps({"by": "teacher", "rule": TakeoverRule().to_dict()})
    elif config.takeover is not None:
        meta["takeover"] = json.dumps({"by": "person", "device": config.takeover, "name": config.takeover_device})
    return meta


def trial_keys(pose: StartPose, trial: int, condition: Condition | None) -> dict[str, str]:
    """The `demotape.session` keys every trial's session has, whatever ran it: its trial and its condition."""
    meta = {"trial": json.dumps({"pose": pose.to_dict(), "trial": trial})}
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


def _loop(config: TrialSettings, goal: GoalSpec, rate_hz: float) -> LoopConfig:
    """A trial's loop: until its timeout (the task's time limit unless the config says), as `config` paces it."""
    return LoopConfig(
        trial_ticks(config.timeout_s, goal, rate_hz),
        realtime=config.paced,
        max_image_age_s=config.max_image_age_s,
        intervention=True,
        frames_as_recorded=True,  # the policy sees what the trainer learned from: the recorded JPEG
    )


def trial_ticks(timeout_s: float | None, goal: GoalSpec, rate_hz: float) -> int:
    """The most ticks a trial runs: its timeout [s] (None: the task's goal.time_limit_s) at `rate_hz` [Hz]."""
    return round((timeout_s if timeout_s is not None else goal.time_limit_s) * rate_hz)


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

    def result(self, stats: LoopStats, path: Path | None) -> TrialResult:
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


class TrialSettings(Protocol):
    """What a sim trial takes from its stage's settings: `DeployConfig`'s fields of these names, or the
    Gymnasium env's (lab/gym `GymConfig`), which mean the same."""

    @property
    def seed(self) -> int: ...
    @property
    def camera_size(self) -> int: ...
    @property
    def target_xy(self) -> tuple[float, float] | None: ...
    @property
    def timeout_s(self) -> float | None: ...
    @property
    def max_image_age_s(self) -> float: ...
    @property
    def workspace(self) -> Path | None: ...
    @property
    def paced(self) -> bool: ...


class OpenTrial(NamedTuple):
    """A sim trial at its start (`open_trial`): the sim set up, the task, its safety workspace, the trial's
    seed (deploy seed, pose, trial), its loop, and which trial it is."""

    sim: SimRobot
    task: Task
    workspace: Workspace
    seed: list[int]
    loop: LoopConfig
    pose: StartPose
    trial: int
    condition: Condition | None


@contextmanager
def open_trial(
    settings: TrialSettings, task: Task, pose: StartPose, trial: int, condition: Condition | None
) -> Iterator[OpenTrial]:
    """The sim of one trial, its condition's scene shown and the arm at the trial's start (`set_up`), open
    while the caller runs it: `run_trial` to its end, the Gymnasium env a step at a time.

    Raises:
        LabError: a bad workspace file, or a start with no joint solution.
    """
    try:
        workspace = task_workspace(task, settings.workspace)
    except RobotError as err:
        raise LabError(str(err)) from err
    sim_config = SimConfig(
        camera_width=settings.camera_size,
        camera_height=settings.camera_size,
        target_xy=settings.target_xy if pose.target_xy is None else pose.target_xy,
    )
    slots = None if condition is None else len(condition.scene.distractors)
    seed = trial_seed(settings.seed, pose.name, trial)
    with SimRobot(sim_config, start_ns=time.time_ns(), task=task, scene_slots=slots) as sim:
        set_up(sim, task.goal, pose, trial_jitter(settings.seed, pose.name, trial), seed, condition)
        yield OpenTrial(sim, task, workspace, seed, _loop(settings, task.goal, sim.rate_hz), pose, trial, condition)


class JudgedTrial(NamedTuple):
    """A trial's loop as judged (`judge_trial`): the source the loop runs, its `until`, and the trial's report."""

    source: CommandSource
    until: Callable[[Observation, Command], bool]
    report: _Report


def judge_trial(trial: OpenTrial, source: CommandSource, policy: PolicySource, stall_s: float | None) -> JudgedTrial:
    """`source` judged tick by tick (`_judging`) and the report of `policy`'s trial (`policy`: the
    `PolicySource` in `source`, whose non-finite outputs it counts)."""
    judge, watched, until = _judging(trial.task, trial.sim, source, stall_s)
    return JudgedTrial(watched, until, _Report(trial.sim, judge, policy, trial.pose, trial.trial, trial.condition))


def trial_plan(trial: OpenTrial, out_dir: Path, seed: int, keys: dict[str, str]) -> SessionPlan:
    """A trial's deploy session in `out_dir`: the sim's keys and world (`seed` the deploy seed), the trial's
    (`trial_keys`), then the stage's own `keys`."""
    plan = SessionPlan.new(out_dir, "deploy").for_sim(trial.sim, trial.workspace, seed)
    return plan.with_metadata(**{**keys, **trial_keys(trial.pose, trial.trial, trial.condition)})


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
    with open_trial(config, task, pose, trial, condition) as opened:
        policy_source = PolicySource(trial_policy(config, policy))
        operator = _operator(config, opened.sim, opened.workspace, task.goal, opened.seed, device)
        source = policy_source if operator is None else TakeoverSource(policy_source, operator)
        # The stall rule is off while someone may take over: a person moves the arm on.
        judged = judge_trial(opened, source, policy_source, config.stall_s if operator is None else None)
        plan = trial_plan(opened, config.out_dir, config.seed, _metadata(config, policy))
        done = plan.run(
            opened.sim,
            judged.source,
            opened.workspace,
            opened.loop,
            until=judged.until,
            summary=judged.report.summary,
            observer=observer,
        )
        if done.stats.interrupted:
            raise KeyboardInterrupt
        return judged.report.result(done.stats, done.path)
