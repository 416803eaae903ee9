"""`demotape deploy`: the paper's closed-loop protocol in the sim, every trial recorded as a deploy session.

At 30 Hz of session clock: image -> policy -> t_network; t_final = t_network + t_safety, clamped to the
robot's speed limits; a non-finite policy output becomes zero twist (and is counted). Success is the
teacher's goal test held for its hold time, within the timeout; for a task with `[[stage]]`s, every stage's goal
held in order (lab/_judge.py: `StageJudge`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from demotape.recorder.tick import TickObserver
from demotape.robot import Robot, RobotError, StartPose
from demotape.robot import Task as TaskSpec

from ._deploy_report import finish
from ._policy import DeployedPolicy, check_family, deploy_task, given_task, resolved
from ._robot_trial import deploy_on_robot
from ._sim_trial import TrialResult, refuse_teacher_takeover, refuse_unreachable, run_trial, unreachable_starts
from ._trials import remember, trial_spec, trial_tasks
from .conditions import Condition, load_conditions
from .config import DeployConfig
from .errors import LabError
from .executor.jobs import ExecutorConfig, Job, threads_per_worker
from .executor.run import run_tasks
from .poses import load_poses


def deploy(
    config: DeployConfig,
    progress: Callable[[str, int, int], None] | None = None,
    observer: TickObserver | None = None,
    *,
    robot: Robot | None = None,
    executor: ExecutorConfig | None = None,
    expect_poses: int | None = None,
    judge: Callable[[], bool | None] | None = None,
) -> dict[str, Any]:
    """Runs every pose x trial, records each trial, writes out_dir/report.json; returns the report.

    With `config.robot` other than "sim" (or an open real `robot` given), one trial runs on that arm instead.

    Args:
        config: the deployment.
        progress: called as progress("trials", done, total).
        observer: a live view of the trials (a TickWriter observer); with it, or a person taking over, the
            trials run in this process one after another.
        robot: an open real arm to run the trial on.
        executor: where the sim's trials run (None: config.workers processes here, each with an equal share of
            the cores; one is this process).
        expect_poses: the pose count the caller expects (`--trials 9x2`): another count is refused.
        judge: on a real arm, asks the operator whether the trial reached the task's goal (True / False / None
            for not judged); without it a real-arm trial is not judged.

    With `config.conditions`, every pose x trial runs under each condition, and the report has success per
    condition (report.json's `conditions`, and report.md).

    Raises:
        LabError: an unreadable policy, pose or condition file, an unreachable start pose, an existing report,
            or a trial that failed twice on a worker.
    """
    if config.robot != "sim" or robot is not None:
        return deploy_on_robot(config, robot, progress, observer, judge)
    prepared = _prepare(config, expect_poses)
    config = prepared.config  # a chunk policy's execution written out
    executor = executor or ExecutorConfig(workers=config.workers)
    remember(config, prepared.policy)  # trials run in this process use it as it is
    threads = 1 if executor.kind == "ray" else threads_per_worker(executor.workers or 1)
    *trials, _ = trial_tasks(
        config, prepared.poses, "deploy", None if executor.inline() else threads, conditions=prepared.conditions
    )
    results: list[TrialResult] = []

    def done(task: Job, result: TrialResult, seconds: float) -> None:
        results.append(result)
        if progress:
            progress("trials", len(results), len(trials))

    if progress:
        progress("trials", 0, len(trials))
    if config.takeover in ("gamepad", "spacemouse") or observer is not None:
        # A person's device and a live view belong to this process: one trial after another, here.
        _run_here(config, prepared.policy, trials, observer, done)
    else:
        failed = run_tasks(trials, executor, done, say=lambda line: None)
        if failed:
            raise LabError(f"{len(failed)} of {len(trials)} trials failed twice; {failed[0].key}: {failed[0].error}")
    return finish(config, prepared.task, prepared.poses, results, prepared.conditions)


class _Prepared(NamedTuple):
    """What a sim deployment runs, read and checked before any trial starts."""

    config: DeployConfig
    policy: DeployedPolicy
    task: TaskSpec
    poses: list[StartPose]
    conditions: list[Condition] | None


def _prepare(config: DeployConfig, expect_poses: int | None) -> _Prepared:
    """Loads the policy, its task, the poses and conditions, refuses what cannot run (an existing report, another
    pose count than expected, an unreachable start) and creates the output directory."""
    from demotape.trainer import Policy, TrainerError

    if config.task is not None:
        given_task(config)  # a bad spec is refused before the policy loads or anything is written
    report_path = config.out_dir / "report.json"
    if report_path.exists() and not config.force:
        raise LabError(f"{report_path} exists; pass --force to replace it")
    try:
        policy = Policy.load(config.policy, runtime=config.runtime)
    except TrainerError as err:
        raise LabError(str(err)) from err
    check_family(config, policy)
    config = resolved(config, policy)
    task_spec = deploy_task(config, policy)
    if config.takeover == "teacher":
        refuse_teacher_takeover(task_spec)
    poses = load_poses(config.poses, task_spec)
    conditions = None if config.conditions is None else load_conditions(config.conditions, task_spec)
    if expect_poses is not None and expect_poses != len(poses):
        raise LabError(f"--trials {expect_poses}x{config.trials}: the pose set has {len(poses)} poses")
    refuse_unreachable(unreachable_starts(task_spec, poses, config.seed, config.trials, config.target_xy))
    try:
        config.out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise LabError(f"cannot create {config.out_dir}: {err.strerror}") from None
    return _Prepared(config, policy, task_spec, poses, conditions)


def _run_here(
    config: DeployConfig,
    policy: DeployedPolicy,
    trials: list[Job],
    observer: TickObserver | None,
    done: Callable[[Job, TrialResult, float], None],
) -> None:
    device = None
    if config.takeover in ("gamepad", "spacemouse"):
        from demotape.robot.devices import open_device

        try:
            device = open_device(config.takeover, config.takeover_device)
        except RobotError as err:
            raise LabError(str(err)) from err
    try:
        for task in trials:
            spec = trial_spec(task)
            done(task, run_trial(config, policy, spec.pose, spec.trial, device, observer, spec.condition), 0.0)
    finally:
        if device is not None:
            device.close()
