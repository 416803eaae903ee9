"""`demotape deploy`: the paper's closed-loop protocol in the sim, every trial recorded as a deploy session.

At 30 Hz of session clock: image -> policy -> t_network; t_final = t_network + t_safety, clamped to the
robot's speed limits; a non-finite policy output becomes zero twist (and is counted). Success is the
teacher's goal test held for its hold time, within the timeout.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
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
    SUMMARY_METADATA,
    SessionWriter,
    Tick,
    TickWriter,
    session_filename,
    sim_session_metadata,
    topics,
)
from demotape.robot import (
    GoalSpec,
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

from ._executor import ExecutorConfig
from .errors import PlayerError

# The paper's protocol: the cup fixed, 9 start poses, 5 close to the cup and 4 further away. Each pose is the
# flange's offset from the goal above the cup [m] (base frame), its tilt about x and y and yaw [deg].
DEFAULT_POSES: tuple[dict[str, Any], ...] = (
    {"name": "close-1", "offset": [0.06, 0.0, 0.03], "tilt": [0, 8], "yaw": 0},
    {"name": "close-2", "offset": [-0.05, 0.05, 0.0], "tilt": [-6, 0], "yaw": 20},
    {"name": "close-3", "offset": [0.0, -0.07, 0.05], "tilt": [8, 0], "yaw": -25},
    {"name": "close-4", "offset": [0.05, 0.06, -0.04], "tilt": [5, -5], "yaw": 40},
    {"name": "close-5", "offset": [-0.07, -0.03, 0.06], "tilt": [0, -8], "yaw": -40},
    {"name": "far-1", "offset": [0.18, 0.1, 0.12], "tilt": [-10, 15], "yaw": 60},
    {"name": "far-2", "offset": [-0.15, 0.15, 0.08], "tilt": [-15, -10], "yaw": -60},
    {"name": "far-3", "offset": [0.15, -0.16, 0.15], "tilt": [15, 10], "yaw": 80},
    {"name": "far-4", "offset": [-0.2, -0.08, -0.05], "tilt": [5, -18], "yaw": -80},
)


# A second set of the same spread (5 close, 4 further; other offsets, tilts and yaws), kept aside: no recipe
# setting is chosen by its results here, so it tells whether a result holds off the poses it was tuned on.
HOLDOUT_POSES: tuple[dict[str, Any], ...] = (
    {"name": "hold-close-1", "offset": [-0.04, -0.06, 0.04], "tilt": [7, 4], "yaw": 30},
    {"name": "hold-close-2", "offset": [0.07, 0.03, -0.03], "tilt": [-4, 7], "yaw": -15},
    {"name": "hold-close-3", "offset": [0.02, 0.07, 0.06], "tilt": [-8, -3], "yaw": 55},
    {"name": "hold-close-4", "offset": [-0.06, 0.02, -0.05], "tilt": [3, -7], "yaw": -50},
    {"name": "hold-close-5", "offset": [0.04, -0.05, 0.01], "tilt": [-5, -6], "yaw": 10},
    {"name": "hold-far-1", "offset": [-0.12, 0.17, 0.1], "tilt": [-12, -12], "yaw": -70},
    {"name": "hold-far-2", "offset": [0.2, 0.05, -0.04], "tilt": [-6, 17], "yaw": 45},
    {"name": "hold-far-3", "offset": [0.05, -0.2, 0.13], "tilt": [16, -5], "yaw": -35},
    {"name": "hold-far-4", "offset": [-0.17, -0.12, 0.05], "tilt": [12, -14], "yaw": 75},
)
POSE_SETS = {"default": DEFAULT_POSES, "holdout": HOLDOUT_POSES}


def load_poses(path: str | Path | None) -> list[dict[str, Any]]:
    """The start poses: a named set ("default", "holdout"; None is "default"), or a TOML (`[[pose]]`
    tables) / JSON (a list) file of them."""
    if path is None:
        return [dict(p) for p in DEFAULT_POSES]
    if str(path) in POSE_SETS:
        return [dict(p) for p in POSE_SETS[str(path)]]
    path = Path(path)
    try:
        text = path.read_text()
        raw = json.loads(text) if path.suffix == ".json" else tomllib.loads(text).get("pose")
    except FileNotFoundError:
        raise PlayerError(f"no such pose file: {path}") from None
    except (ValueError, tomllib.TOMLDecodeError) as err:
        raise PlayerError(f"{path} is not a valid pose file: {err}") from None
    if not isinstance(raw, list) or not raw:
        raise PlayerError(f"{path}: expected a non-empty list of poses ([[pose]] in TOML)")
    poses = []
    for i, p in enumerate(raw):
        try:
            offset = [float(v) for v in p["offset"]]
            tilt = [float(v) for v in p.get("tilt", [0.0, 0.0])]
        except (KeyError, TypeError, ValueError):
            raise PlayerError(f"{path}: pose {i} needs offset = [x, y, z] (and optional tilt = [x, y], yaw)") from None
        if len(offset) != 3 or len(tilt) != 2:
            raise PlayerError(f"{path}: pose {i}: offset has 3 numbers, tilt 2")
        poses.append(
            {
                "name": str(p.get("name", f"pose-{i + 1}")),
                "offset": offset,
                "tilt": tilt,
                "yaw": float(p.get("yaw", 0.0)),
            }
        )
    return poses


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

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise PlayerError(f"DeployConfig.trials must be >= 1, got {self.trials}")
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise PlayerError(f"DeployConfig.timeout_s must be > 0, got {self.timeout_s}")
        if not self.max_image_age_s > 0:
            raise PlayerError(f"DeployConfig.max_image_age_s must be > 0, got {self.max_image_age_s}")
        if self.workers < 1:
            raise PlayerError(f"DeployConfig.workers must be >= 1, got {self.workers}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values."""
        d = asdict(self)
        for key in ("policy", "out_dir", "poses", "workspace"):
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
    return meta


def run_trial(config: DeployConfig, policy: Any, pose: dict[str, Any], trial: int) -> TrialResult:
    """One closed-loop trial from a start pose; records it as a deploy session and returns its outcome."""
    goal = GoalSpec()
    try:
        workspace = load_workspace(config.workspace)
    except RobotError as err:
        raise PlayerError(str(err)) from None
    hold_ticks = math.ceil(TeacherConfig().goal_hold_s * 30.0)
    # crc32, not hash(): str hashes change per process, and the trials must repeat from the seed.
    rng = np.random.default_rng([config.seed, zlib.crc32(pose["name"].encode()), trial])
    jitter = np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 2.0, 3)])  # [m], [deg]
    started = datetime.now(UTC)
    session_id = uuid.uuid4().hex
    with SimRobot(
        SimConfig(camera_width=config.camera_size, camera_height=config.camera_size, cup_xy=config.cup_xy),
        start_ns=time.time_ns(),
    ) as sim:
        target = goal.target(sim.cup_position()) + np.asarray(pose["offset"]) + jitter[:3]
        try:
            sim.set_joints(sim.solve_ik(target, _start_rotation(sim, pose, jitter)))
        except RobotError as err:
            raise PlayerError(f"start pose {pose['name']}: {err}") from None
        path = config.out_dir / session_filename("deploy", started, session_id)
        meta = {SESSION_METADATA: _metadata(config, sim, policy, session_id, started, pose, trial, workspace, goal)}
        cup = tuple(float(v) for v in sim.cup_position())
        with SessionWriter(
            path, (*topics.DEPLOY_TOPICS, topics.CUP_POSE), meta, [("world.xml", "application/xml", sim.mjcf.encode())]
        ) as w:
            pipe = TickWriter(w, 90)
            held = nonfinite = stale = 0
            success_tick: int | None = None
            start = time.perf_counter()
            max_ticks = round(config.timeout_s * sim.rate_hz)
            max_age_ns = round(config.max_image_age_s * 1e9)
            last_frame_ns: int | None = None
            for tick in range(max_ticks):
                obs = sim.observe()
                now = sim.now_ns()
                if now - obs.stamp_ns > max_age_ns:
                    # No new frame for too long: stop, whatever the policy or the workspace would say.
                    stale += 1
                    net = safety = Twist()
                    applied = sim.command(Twist())
                else:
                    out = policy(obs.image)
                    if not np.all(np.isfinite(out)):
                        nonfinite += 1
                        out = np.zeros(6)
                    net = Twist.from_array(out)
                    safety = workspace.safety_twist(obs.ee_pose)
                    applied = sim.command(net + safety)
                new_frame = obs.stamp_ns != last_frame_ns  # a frame is recorded once, when it arrives
                last_frame_ns = obs.stamp_ns
                pipe.put(
                    Tick(
                        now,
                        obs.image if new_frame else None,
                        obs.ee_pose,
                        obs.joints,
                        Twist(),
                        safety,
                        applied,
                        False,
                        cup,
                        policy=net,
                        image_stamp=obs.stamp_ns,
                    )
                )
                held = held + 1 if at_goal(obs.ee_pose, sim.cup_position(), goal) else 0
                if held >= hold_ticks:
                    success_tick = tick
                    break
            loop_hz = (tick + 1) / max(time.perf_counter() - start, 1e-9)
            pipe.join()
            final = goal_error(sim.ee_pose(), sim.cup_position())
            ttg = None if success_tick is None else (success_tick + 1) / sim.rate_hz
            outcome = {
                "success": success_tick is not None,
                "time_to_goal_s": ttg,
                "final_offset_m": final.offset_m,
                "final_height_m": final.height_m,
                "final_tilt_deg": final.tilt_deg,
                "nonfinite_policy_outputs": nonfinite,
                "stale_image_ticks": stale,
                "pose": pose["name"],
                "trial": trial,
            }
            w.add_metadata(
                SUMMARY_METADATA,
                {"frames": str(w.counts[topics.IMAGE.name]), "ended": "complete", "outcome": json.dumps(outcome)},
            )
    return TrialResult(
        pose["name"],
        trial,
        success_tick is not None,
        ttg,
        final.offset_m,
        final.tilt_deg,
        tick + 1,
        nonfinite,
        stale,
        loop_hz,
        path,
    )


def deploy(
    config: DeployConfig,
    progress: Callable[[str, int, int], None] | None = None,
    executor: ExecutorConfig | None = None,
) -> dict[str, Any]:
    """Runs every pose x trial, records each trial, writes out_dir/report.json; returns the report.

    Args:
        config: the deployment.
        progress: called as progress("trials", done, total).
        executor: where the trials run (None: config.workers processes here, each with an equal share of the
            cores; one is this process).

    Raises:
        PlayerError: an unreadable policy or pose file, an unreachable start pose, an existing report, or a
            trial that failed twice on a worker.
    """
    from demotape.trainer import Policy, TrainerError

    from ._executor import run_tasks, threads_per_worker
    from ._trials import remember, trial_tasks

    report_path = config.out_dir / "report.json"
    if report_path.exists() and not config.force:
        raise PlayerError(f"{report_path} exists; pass --force to replace it")
    poses = load_poses(config.poses)
    try:
        policy = Policy.load(config.policy, runtime=config.runtime)
    except TrainerError as err:
        raise PlayerError(str(err)) from None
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
    failed = run_tasks(trials, executor, done, say=lambda line: None)
    if failed:
        raise PlayerError(f"{len(failed)} of {len(trials)} trials failed twice; {failed[0].key}: {failed[0].error}")
    return finish(config, poses, results)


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
        "overall": {**summary(results), "loop_hz_median": float(np.median([r.loop_hz for r in results]))},
        "poses": [{"pose": p["name"], **summary([r for r in results if r.pose == p["name"]])} for p in poses],
        "trials": [{**r._asdict(), "path": str(r.path)} for r in results],
    }
