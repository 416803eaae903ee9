"""`demotape deploy --robot ur`: one closed-loop trial on a real arm, recorded as a deploy session.

On a real arm there is no teleport to a start pose and no privileged cup: the trial starts where the operator
left the arm and runs the same loop as in the sim (image -> policy -> t_final = t_network + t_safety, capped
at the robot TOML's speeds) until the timeout or Ctrl-C. There is no goal test (it needs the target's
position, which only the sim knows): the operator judges success at the terminal where one is (`judge`), else
the report says it was not judged; the session file shows what happened either way.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from demotape._io import write_text_atomic
from demotape.recorder import LoopConfig, LoopStats, SessionOutcome, SessionPlan
from demotape.recorder.tick import TickObserver
from demotape.robot import (
    Event,
    Observation,
    ObservationPolicy,
    PolicyFn,
    PolicySource,
    Robot,
    RobotError,
    Twist,
    UrConfig,
    Workspace,
    load_workspace,
    open_robot,
    workspace_path,
)

from ._policy import DeployedPolicy, check_family, deploy_task, policy_info, resolved, trial_policy
from .config import DeployConfig
from .errors import LabError

JUDGED = "success judged by the operator at the arm (real arms have no goal test: only the sim knows the target)"
NOT_JUDGED = (
    "success is not judged on a real arm: the goal test needs the cup's position, which only the sim knows; "
    "look at the session file (demotape view) to see where the camera ended"
)


def _workspace(config: DeployConfig, robot: Robot | None) -> Workspace:
    """The cell's safety workspace: --workspace, else the robot TOML's `robot.workspace`; never the sim's."""
    ur = getattr(robot, "config", None)
    if config.workspace is None and isinstance(ur, UrConfig) and ur.workspace is not None:
        return load_workspace(ur.workspace)  # an open arm given by the caller
    return load_workspace(workspace_path(config.robot, config.robot_config, config.workspace, config.camera))


class _LoggedRobot:
    """The robot as the loop sees it, keeping a copy of its events (faults) for the report."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.events: list[Event] = []

    @property
    def rate_hz(self) -> float:
        return self.robot.rate_hz

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.robot.joint_names

    def now_ns(self) -> int:
        return self.robot.now_ns()

    def observe(self) -> Observation:
        return self.robot.observe()

    def command(self, twist: Twist) -> Twist:
        return self.robot.command(twist)

    def close(self) -> None:
        self.robot.close()

    def poll_events(self) -> list[Event]:
        poll = getattr(self.robot, "poll_events", None)
        got = list(poll()) if poll is not None else []
        self.events.extend(got)
        return got


def _warm_up(policy: PolicyFn | ObservationPolicy, robot: Robot) -> None:
    """Calls the policy once on the arm's view: a policy's first call is slow (allocation, thread pools); made
    before the loop, it cannot trip the arm's watchdog (a chunk policy's runner forgets the call: its source
    resets it)."""
    first = robot.observe()
    if isinstance(policy, ObservationPolicy):
        policy.observe(first)
    elif getattr(policy, "needs_down", False):
        policy(first.image, first.ee_pose.down)
    else:
        policy(first.image)


def _trial(
    done: SessionOutcome, success: bool | None, events: list[Event], nonfinite: int, rate_hz: float
) -> dict[str, Any]:
    """A real-arm trial as the report lists it: its session, the operator's verdict, its counts and events."""
    stats = done.stats
    return {
        "path": str(done.path),
        "success": success,
        "ended": "interrupted" if stats.interrupted else "timeout",
        "steps": stats.ticks,
        "duration_s": stats.ticks / rate_hz,
        "frames": done.frames,
        "events": [{"kind": e.kind, "message": e.message} for e in events],
        "nonfinite_outputs": nonfinite,
        "stale_image_ticks": stats.stale_ticks,
        "loop_hz": stats.loop_hz,
    }


def run_robot_trial(
    config: DeployConfig,
    policy: DeployedPolicy,
    robot: Robot,
    workspace: Workspace,
    progress: Callable[[int, int], None] | None = None,
    observer: TickObserver | None = None,
    judge: Callable[[], bool | None] | None = None,
) -> dict[str, Any]:
    """One trial from wherever the arm is; records it as a deploy session and returns its outcome.

    Args:
        config: the DeployConfig (timeout, stale-frame rule, output directory).
        policy: image -> twist callable with a `.meta` dict (a trainer Policy).
        robot: the open backend (not closed here).
        workspace: the cell's safety workspace, base frame.
        progress: called as progress(ticks_done, max_ticks).
        observer: a live view of the trial (a TickWriter observer).
        judge: asks the operator whether the arm reached the task's goal (None: not judged), after the arm
            stops and before the session file is finished, so the answer is in it.
    """
    plan = SessionPlan.new(config.out_dir, "deploy")
    task = deploy_task(config, policy)
    plan = plan.for_robot(robot, workspace, task).with_metadata(
        deploy_config=json.dumps(config.to_dict()),
        policy=json.dumps(policy_info(config, policy)),
        trial=json.dumps({"start": "where the operator left the arm", "trial": 0}),
    )
    runs = trial_policy(config, policy)
    _warm_up(runs, robot)
    source = PolicySource(runs)
    log = _LoggedRobot(robot)

    verdict: list[bool | None] = [None]

    def outcome(stats: LoopStats) -> dict[str, str]:
        verdict[0] = judge() if judge is not None else None
        note = NOT_JUDGED if verdict[0] is None else JUDGED
        judged = {"success": verdict[0], "note": note, "events": [e.kind for e in log.events]}
        return {"outcome": json.dumps({**judged, "nonfinite_policy_outputs": source.nonfinite})}

    timeout_s = config.timeout_s if config.timeout_s is not None else task.goal.time_limit_s

    done = plan.run(
        log,
        source,
        workspace,
        LoopConfig(
            round(timeout_s * robot.rate_hz),
            max_image_age_s=config.max_image_age_s,
            intervention=True,
            frames_as_recorded=True,  # a camera that sends JPEG is recorded and shown as sent
        ),
        progress=progress,
        observer=observer,
        summary=outcome,
    )
    return _trial(done, verdict[0], log.events, source.nonfinite, robot.rate_hz)


def deploy_on_robot(
    config: DeployConfig,
    robot: Robot | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    observer: TickObserver | None = None,
    judge: Callable[[], bool | None] | None = None,
) -> dict[str, Any]:
    """One trial on `config.robot` (or the given open `robot`); writes out_dir/report.json and returns it;
    `judge` asks the operator whether it reached the goal (see run_robot_trial).

    Raises:
        LabError: no safety workspace, an unreadable policy, an existing report, or a backend that fails.
    """
    from demotape.trainer import Policy, TrainerError

    report_path = config.out_dir / "report.json"
    if report_path.exists() and not config.force:
        raise LabError(f"{report_path} exists; pass --force to replace it")
    try:
        workspace = _workspace(config, robot)
        policy = Policy.load(config.policy, runtime=config.runtime)
    except (RobotError, TrainerError) as err:
        raise LabError(str(err)) from err
    check_family(config, policy)
    config = resolved(config, policy)
    try:
        config.out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise LabError(f"cannot create {config.out_dir}: {err.strerror}") from None
    owned = robot is None
    try:
        if robot is None:
            robot = open_robot(config.robot, config.robot_config, config.camera)

        def ticks(done: int, total: int) -> None:
            if progress is not None:
                progress("trial", done, total)

        trial = run_robot_trial(config, policy, robot, workspace, ticks, observer, judge)
    except RobotError as err:
        raise LabError(str(err)) from err
    finally:
        if owned and robot is not None:
            robot.close()
    report = {
        "format_version": 1,
        "kind": "demotape.deploy",
        "config": config.to_dict(),
        "robot": config.robot,
        "success_judged": trial["success"] is not None,
        "note": NOT_JUDGED if trial["success"] is None else JUDGED,
        "trials": [trial],
    }
    write_text_atomic(report_path, json.dumps(report, indent=2) + "\n")
    return report
