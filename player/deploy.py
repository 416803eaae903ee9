"""`demotape deploy`: the paper's closed-loop protocol in the sim, every trial recorded as a deploy session.

At 30 Hz of session clock: image -> policy -> t_network; t_final = t_network + t_safety, clamped to the
robot's speed limits; a non-finite policy output becomes zero twist (and is counted). Success is the
teacher's goal test held for its hold time, within the timeout.
"""

from __future__ import annotations

import json
import math
import time
import uuid
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from demotape._io import write_text_atomic
from demotape.recorder import (
    SESSION_METADATA,
    LoopConfig,
    LoopStats,
    run_session,
    session_filename,
    sim_cup,
    sim_session_metadata,
    topics,
)
from demotape.robot import (
    BACKENDS,
    Command,
    GoalSpec,
    Observation,
    Robot,
    RobotError,
    SimConfig,
    SimRobot,
    TeacherConfig,
    Twist,
    at_goal,
    goal_error,
    load_workspace,
)
from demotape.robot._geometry import rotvec_to_matrix
from demotape.robot.takeover import TakeoverRule, TakeoverSource, TeacherTakeover

from ._executor import ExecutorConfig
from .errors import PlayerError
from .poses import load_poses

TAKEOVERS = (None, "teacher", "gamepad", "spacemouse")


@dataclass(frozen=True)
class DeployConfig:
    """Settings of `demotape deploy`.

    Attributes:
        policy: RUN_DIR/model.pt.
        out_dir: where the trial sessions and report.json go.
        trials: trials per start pose.
        poses: start-pose file or named set ("default", "holdout"; None: the paper-like default set of 9).
        seed: seeds the trial-level start noise (so a pose's trials differ).
        timeout_s: session-clock time a trial may take [s].
        camera_size: rendered image size [px] (the policy resizes as in training).
        runtime: policy runtime: "auto" (ONNX Runtime where installed, else torch), "onnxruntime" or "torch".
        cup_xy: the fixed cup position [m].
        workspace: safety workspace TOML file; None is the cup scene's default.
        max_image_age_s: a tick whose camera frame is older than this commands zero twist (a frozen or
            stalled camera must stop the arm, not let it act on an old view) [s].
        force: overwrite an earlier report in out_dir.
        workers: trials run in this many processes at once, each with an equal share of the cores for
            inference (1: in this process). Trials are seeded per (seed, pose, trial): any count gives the
            same trials.
        takeover: who may take over from the policy (HG-DAgger): None, "teacher" (the scripted teacher by
            its documented rule, robot/takeover.py), "gamepad" or "spacemouse" (a person holding the takeover
            button). The corrections are recorded as demonstrations.
        takeover_device: which device (a part of its name; "" for the first).
        takeover_map: the device's mapping TOML (None: the shipped default).
        realtime: pace trials to the wall clock (on by default when a person takes over).
        robot: the backend, "sim" or "ur". On a real arm ("ur") one trial runs from wherever the arm is,
            until the timeout or Ctrl-C, and success is not judged (player/_robot_trial.py).
        robot_config: the robot TOML ("ur" only).
        camera: replaces the robot TOML's camera source ("ur" only).
    """

    policy: Path
    out_dir: Path
    trials: int = 2
    poses: Path | str | None = None
    seed: int = 0
    timeout_s: float = 60.0
    camera_size: int = 224
    runtime: str = "auto"
    cup_xy: tuple[float, float] = (0.45, 0.0)
    workspace: Path | None = None
    max_image_age_s: float = 0.2
    force: bool = False
    workers: int = 1
    takeover: str | None = None
    takeover_device: str = ""
    takeover_map: Path | None = None
    realtime: bool | None = None
    robot: str = "sim"
    robot_config: Path | None = None
    camera: str | None = None

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise PlayerError(f"DeployConfig.trials must be >= 1, got {self.trials}")
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise PlayerError(f"DeployConfig.timeout_s must be > 0, got {self.timeout_s}")
        if not self.max_image_age_s > 0:
            raise PlayerError(f"DeployConfig.max_image_age_s must be > 0, got {self.max_image_age_s}")
        if self.workers < 1:
            raise PlayerError(f"DeployConfig.workers must be >= 1, got {self.workers}")
        if self.takeover not in TAKEOVERS:
            raise PlayerError(f"DeployConfig.takeover must be one of {TAKEOVERS[1:]} or None, got {self.takeover!r}")
        if self.takeover in ("gamepad", "spacemouse") and self.workers > 1:
            raise PlayerError("DeployConfig: a person taking over needs workers = 1 (one trial at a time)")
        if self.robot not in BACKENDS:
            raise PlayerError(f"DeployConfig.robot must be one of {', '.join(BACKENDS)}, got {self.robot!r}")
        if self.robot != "sim" and self.takeover is not None:
            raise PlayerError("DeployConfig.takeover runs in the sim only: a real-arm trial runs the policy alone")

    @property
    def paced(self) -> bool:
        """Whether trials run in real time."""
        return self.realtime if self.realtime is not None else self.takeover in ("gamepad", "spacemouse")

    def to_dict(self) -> dict[str, Any]:
        """Plain values."""
        d = asdict(self)
        for key in ("policy", "out_dir", "poses", "workspace", "takeover_map", "robot_config"):
            d[key] = None if d[key] is None else str(d[key])
        return d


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


def _start_rotation(sim: SimRobot, pose: dict[str, Any], jitter: np.ndarray) -> np.ndarray:
    tilt = np.radians([pose["tilt"][0] + jitter[3], pose["tilt"][1] + jitter[4], 0.0])
    yaw = np.radians([0.0, 0.0, pose["yaw"] + jitter[5]])
    return np.asarray(rotvec_to_matrix(tilt) @ rotvec_to_matrix(yaw) @ sim.ee_rotation())


def _metadata(
    config: DeployConfig,
    sim: SimRobot,
    policy: Any,
    session_id: str,
    started: datetime,
    pose: dict[str, Any],
    trial: int,
    workspace: Any,
    goal: GoalSpec,
) -> dict[str, str]:
    meta = sim_session_metadata("deploy", sim, session_id, started, config.seed, workspace, goal)
    policy_info = {
        "path": str(config.policy),
        "shard": policy.meta.get("shard"),
        "epoch": policy.meta.get("epoch"),
        "runtime": getattr(policy, "runtime", config.runtime),  # any callable with .meta may drive a trial
    }
    meta.update(
        deploy_config=json.dumps(config.to_dict()),
        policy=json.dumps(policy_info),
        trial=json.dumps({"pose": pose, "trial": trial}),
    )
    if config.takeover == "teacher":
        meta["takeover"] = json.dumps({"by": "teacher", "rule": TakeoverRule().to_dict()})
    elif config.takeover is not None:
        meta["takeover"] = json.dumps({"by": "person", "device": config.takeover, "name": config.takeover_device})
    return meta


class PolicySource:
    """A policy as the loop's command source: image -> twist; a non-finite output becomes zero (counted)."""

    def __init__(self, policy: Callable[[np.ndarray], np.ndarray]) -> None:
        self.policy = policy
        self.nonfinite = 0

    def act(self, obs: Observation) -> Command:
        out = self.policy(obs.image)
        if not np.all(np.isfinite(out)):
            self.nonfinite += 1
            out = np.zeros(6)
        return Command(policy=Twist.from_array(out))


def _operator(config: DeployConfig, sim: SimRobot, workspace: Any, goal: GoalSpec, seed: list[int], device: Any) -> Any:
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
        raise PlayerError(str(err)) from err
    return DeviceSource(device, mapping)


def run_trial(
    config: DeployConfig,
    policy: Any,
    pose: dict[str, Any],
    trial: int,
    device: Any = None,
    observer: Any = None,
) -> TrialResult:
    """One closed-loop trial from a start pose; records it as a deploy session and returns its outcome.

    Args:
        device: the person's input device when `config.takeover` names one (opened once for all trials).
        observer: a live view of the trial (a TickWriter observer).
    """
    goal = GoalSpec()
    try:
        workspace = load_workspace(config.workspace)
    except RobotError as err:
        raise PlayerError(str(err)) from err
    hold_ticks = math.ceil(TeacherConfig().goal_hold_s * 30.0)
    # crc32, not hash(): str hashes change per process, and the trials must repeat from the seed.
    trial_seed = [config.seed, zlib.crc32(pose["name"].encode()), trial]
    rng = np.random.default_rng(trial_seed)
    jitter = np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 2.0, 3)])  # [m], [deg]
    started = datetime.now(UTC)
    session_id = uuid.uuid4().hex
    with SimRobot(
        SimConfig(
            camera_width=config.camera_size,
            camera_height=config.camera_size,
            cup_xy=tuple(pose.get("cup_xy", config.cup_xy)),
        ),
        start_ns=time.time_ns(),
    ) as sim:
        target = goal.target(sim.cup_position()) + np.asarray(pose["offset"]) + jitter[:3]
        try:
            sim.set_joints(sim.solve_ik(target, _start_rotation(sim, pose, jitter)))
        except RobotError as err:
            raise PlayerError(f"start pose {pose['name']}: {err}") from None
        path = config.out_dir / session_filename("deploy", started, session_id)
        meta = {SESSION_METADATA: _metadata(config, sim, policy, session_id, started, pose, trial, workspace, goal)}
        cup = sim_cup(sim)
        policy_source = PolicySource(policy)
        operator = _operator(config, sim, workspace, goal, trial_seed, device)
        source = policy_source if operator is None else TakeoverSource(policy_source, operator)
        held = 0

        def at_goal_held(obs: Observation, command: Command) -> bool:
            nonlocal held
            held = held + 1 if at_goal(obs.ee_pose, sim.cup_position(), goal) else 0
            return held >= hold_ticks

        def outcome(stats: LoopStats) -> dict[str, str]:
            final = goal_error(sim.ee_pose(), sim.cup_position())
            ttg = stats.ticks / sim.rate_hz if stats.stopped_by_until else None
            return {
                "outcome": json.dumps(
                    {
                        "success": stats.stopped_by_until,
                        "time_to_goal_s": ttg,
                        "final_offset_m": final.offset_m,
                        "final_height_m": final.height_m,
                        "final_tilt_deg": final.tilt_deg,
                        "nonfinite_policy_outputs": policy_source.nonfinite,
                        "takeovers": stats.takeovers,
                        "takeover_s": stats.takeover_ticks / sim.rate_hz,
                        "stale_image_ticks": stats.stale_ticks,
                        "pose": pose["name"],
                        "trial": trial,
                    }
                )
            }

        loop = LoopConfig(
            round(config.timeout_s * sim.rate_hz),
            realtime=config.paced,
            max_image_age_s=config.max_image_age_s,
            intervention=True,
        )
        done = run_session(
            sim,
            source,
            workspace,
            path,
            (*topics.DEPLOY_TOPICS, topics.CUP_POSE),
            meta,
            loop,
            attachments=[("world.xml", "application/xml", sim.mjcf.encode())],
            cup=lambda: cup,
            until=at_goal_held,
            summary=outcome,
            observer=observer,
        )
        if done.stats.interrupted:
            raise KeyboardInterrupt
        stats = done.stats
        final = goal_error(sim.ee_pose(), sim.cup_position())
        ttg = stats.ticks / sim.rate_hz if stats.stopped_by_until else None
    return TrialResult(
        pose["name"],
        trial,
        stats.stopped_by_until,
        ttg,
        final.offset_m,
        final.tilt_deg,
        stats.ticks,
        policy_source.nonfinite,
        stats.stale_ticks,
        stats.loop_hz,
        path,
        stats.takeovers,
        stats.takeover_ticks / sim.rate_hz,
    )


def deploy(
    config: DeployConfig,
    progress: Callable[[str, int, int], None] | None = None,
    observer: Any = None,
    *,
    robot: Robot | None = None,
    executor: ExecutorConfig | None = None,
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

    Raises:
        PlayerError: an unreadable policy or pose file, an unreachable start pose, an existing report, or a
            trial that failed twice on a worker.
    """
    from demotape.trainer import Policy, TrainerError

    if config.robot != "sim" or robot is not None:
        from ._robot_trial import deploy_on_robot

        return deploy_on_robot(config, robot, progress, observer)

    from ._executor import run_tasks, threads_per_worker
    from ._trials import remember, trial_tasks

    report_path = config.out_dir / "report.json"
    if report_path.exists() and not config.force:
        raise PlayerError(f"{report_path} exists; pass --force to replace it")
    poses = load_poses(config.poses)
    try:
        policy = Policy.load(config.policy, runtime=config.runtime)
    except TrainerError as err:
        raise PlayerError(str(err)) from err
    try:
        config.out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PlayerError(f"cannot create {config.out_dir}: {err.strerror}") from None
    executor = executor or ExecutorConfig(workers=config.workers)
    remember(config, policy)  # trials run in this process use it as it is
    threads = 1 if executor.kind == "ray" else threads_per_worker(executor.workers or 1)
    *trials, _ = trial_tasks(config, poses, "deploy", None if executor.inline() else threads)
    results: list[TrialResult] = []

    def done(task: Any, result: TrialResult, seconds: float) -> None:
        results.append(result)
        if progress:
            progress("trials", len(results), len(trials))

    if progress:
        progress("trials", 0, len(trials))
    if config.takeover in ("gamepad", "spacemouse") or observer is not None:
        # A person's device and a live view belong to this process: one trial after another, here.
        _run_here(config, policy, trials, observer, done)
        return finish(config, poses, results)
    failed = run_tasks(trials, executor, done, say=lambda line: None)
    if failed:
        raise PlayerError(f"{len(failed)} of {len(trials)} trials failed twice; {failed[0].key}: {failed[0].error}")
    return finish(config, poses, results)


def _run_here(config: DeployConfig, policy: Any, trials: list[Any], observer: Any, done: Callable[..., None]) -> None:
    device = None
    if config.takeover in ("gamepad", "spacemouse"):
        from demotape.recorder.teleop import open_device

        try:
            device = open_device(config.takeover, config.takeover_device)
        except RobotError as err:
            raise PlayerError(str(err)) from err
    try:
        for task in trials:
            _, pose, trial, _ = task.args
            done(task, run_trial(config, policy, pose, trial, device, observer), 0.0)
    finally:
        if device is not None:
            device.close()


def finish(config: DeployConfig, poses: list[dict[str, Any]], results: list[TrialResult]) -> dict[str, Any]:
    """The report of `results` (in any order) in pose and trial order, written to out_dir/report.json."""
    order = {(p["name"], t): k * config.trials + t for k, p in enumerate(poses) for t in range(config.trials)}
    report = _report(config, poses, sorted(results, key=lambda r: order[(r.pose, r.trial)]))
    write_text_atomic(config.out_dir / "report.json", json.dumps(report, indent=2) + "\n")
    return report


def _report(config: DeployConfig, poses: list[dict[str, Any]], results: list[TrialResult]) -> dict[str, Any]:
    def summary(rs: list[TrialResult]) -> dict[str, Any]:
        times = [r.time_to_goal_s for r in rs if r.time_to_goal_s is not None]
        return {
            "trials": len(rs),
            "successes": sum(r.success for r in rs),
            "success_rate": sum(r.success for r in rs) / len(rs) if rs else None,
            "mean_time_to_goal_s": float(np.mean(times)) if times else None,
        }

    return {
        "format_version": 1,
        "kind": "demotape.deploy",
        "config": config.to_dict(),
        "overall": {
            **summary(results),
            "loop_hz_median": float(np.median([r.loop_hz for r in results])),
            "takeovers": sum(r.takeovers for r in results),
            "takeover_s": sum(r.takeover_s for r in results),
            "trials_with_takeover": sum(r.takeovers > 0 for r in results),
        },
        "poses": [{"pose": p["name"], **summary([r for r in results if r.pose == p["name"]])} for p in poses],
        "trials": [{**r._asdict(), "path": str(r.path)} for r in results],
    }
