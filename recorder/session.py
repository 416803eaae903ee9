"""Recording a scripted-teacher teleop session in the sim: one session, one MCAP file.

The session runs the shared control loop (`loop.run_loop`) with the teacher as its command source; encoding
and writing run on the TickWriter's thread.
"""

from __future__ import annotations

import json
import math
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

from demotape._version import __version__
from demotape.robot import (
    GoalSpec,
    Scene,
    ScriptedTeacher,
    SimConfig,
    SimRobot,
    Task,
    TeacherSource,
    Workspace,
    load_task,
    load_workspace,
)

from .config import RecordConfig
from .discard import DiscardingSource, KeyPresses
from .errors import RecorderError
from .loop import LoopConfig, LoopStats, run_session
from .tick import TickObserver
from .topics import SCENE, SESSION_METADATA, SIM_TELEOP_TOPICS

FORMAT_VERSION = 1


class RecordResult(NamedTuple):
    """What a recording produced."""

    path: Path
    frames: int
    demos: int
    recorded_s: float
    duration_s: float
    interrupted: bool
    discarded: tuple[int, ...] = ()  # demos dropped with the discard key (in the edits sidecar)
    loop: LoopStats | None = None  # what the loop did: tick times, stale ticks, wall time


def session_filename(kind: str, started: datetime, session_id: str) -> str:
    """`KIND-YYYYmmddTHHMMSSZ-ID8.mcap`: sorts by start time, unique per session."""
    return f"{kind}-{started.strftime('%Y%m%dT%H%M%SZ')}-{session_id[:8]}.mcap"


def sim_cup(sim: SimRobot) -> tuple[float, ...]:
    """The task target's pose as a plain tuple (what /world/cup_pose records): its position [m], and where it
    is turned about the vertical, its quaternion (x, y, z, w) after it."""
    x, y, z = (float(v) for v in sim.cup_position())
    yaw = sim.cup_yaw()
    if yaw == 0.0:
        return x, y, z
    return x, y, z, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def task_metadata(task: Task) -> dict[str, str]:
    """The session keys naming the task: its name, the whole spec (JSON of its TOML layout) and its digest."""
    return {"task": task.name, "task_spec": json.dumps(task.to_dict()), "task_digest": task.digest()}


def scene_json(scene: Callable[[], Scene | None]) -> Callable[[], str | None]:
    """The scene shown now as `/scene` JSON (`Scene.to_dict()`), serialised once per scene: a loop's `scene`."""
    last: list[Any] = [None, None]

    def now() -> str | None:
        shown = scene()
        if shown is None:
            return None
        if shown is not last[0]:
            last[:] = [shown, json.dumps(shown.to_dict())]
        return str(last[1])

    return now


def task_workspace(task: Task, path: Path | None) -> Workspace:
    """The safety workspace of a session: the file given, else the task's own."""
    return load_workspace(path) if path is not None else task.workspace()


def sim_session_metadata(
    kind: str, sim: SimRobot, session_id: str, started: datetime, seed: int, workspace: Any, goal: GoalSpec
) -> dict[str, str]:
    """The `demotape.session` keys every sim session carries (docs/format.md), as MCAP metadata strings.

    Stage-specific keys (the teacher and record config, or the deploy config and policy) are added by the
    caller.
    """
    rate = sim.rate_hz
    meta = {
        "format_version": str(FORMAT_VERSION),
        "session_id": session_id,
        "kind": kind,
        **task_metadata(sim.task),
        "robot": "sim:ur5e",
        "started_at": started.isoformat().replace("+00:00", "Z"),
        "clock": "sim: starts at the real start time, advances one period per tick",
        "camera_width": str(sim.config.camera_width),
        "camera_height": str(sim.config.camera_height),
        "camera_fovy_deg": str(sim.config.fovy_deg),
        "rates": json.dumps({"camera_hz": rate, "control_hz": rate, "recording_hz": 1.0}),
        "seed": str(seed),
        "safety_workspace": json.dumps(workspace.to_dict()),
        "goal": json.dumps(goal.to_dict()),
        "sim": json.dumps(sim.config.to_dict()),
        "demotape_version": __version__,
    }
    if sim.task.variation is not None:  # what the scene was varied in; the /scene topic has what it showed
        meta["variation"] = json.dumps(sim.task.variation.to_dict())
    return meta


def robot_session_metadata(
    kind: str, robot: Any, session_id: str, started: datetime, workspace: Any, task: Task | None = None
) -> dict[str, str]:
    """The `demotape.session` keys of a session on a robot other than the sim (docs/format.md).

    `robot.metadata()`, where the backend has it, gives the backend's name, the controller's model and serial
    where it reports them, its settings and the camera's (stored as JSON under `robot_backend`).
    """
    info: dict[str, Any] = robot.metadata() if hasattr(robot, "metadata") else {}
    camera = info.get("camera", {})
    rate = robot.rate_hz
    meta = {
        "format_version": str(FORMAT_VERSION),
        "session_id": session_id,
        "kind": kind,
        **task_metadata(task or load_task()),
        "robot": str(info.get("robot", type(robot).__name__)),
        "started_at": started.isoformat().replace("+00:00", "Z"),
        "clock": "wall: UNIX epoch; a frame is stamped when it arrives from the camera",
        "rates": json.dumps({"camera_hz": rate, "control_hz": rate, "recording_hz": 1.0}),
        "safety_workspace": json.dumps(workspace.to_dict()),
        "robot_backend": json.dumps(info),
        "demotape_version": __version__,
    }
    for key in ("width", "height", "fovy_deg"):
        if camera.get(key) is not None:
            meta[f"camera_{key}"] = str(camera[key])
    return meta


def _session_metadata(
    config: RecordConfig, sim: SimRobot, teacher: ScriptedTeacher, session_id: str, started: datetime
) -> dict[str, str]:
    meta = sim_session_metadata("teleop", sim, session_id, started, config.seed, teacher.workspace, teacher.goal)
    meta.update(teacher=json.dumps(teacher.config.to_dict()), record_config=json.dumps(config.to_dict()))
    return meta


def record_session(
    config: RecordConfig,
    progress: Callable[[int, int], None] | None = None,
    keys: KeyPresses | None = None,
    observer: TickObserver | None = None,
    opened: Callable[[Path], None] | None = None,
) -> RecordResult:
    """Records one scripted-teacher teleop session in the sim.

    Args:
        config: what to record.
        progress: called as progress(ticks_done, ticks_total) every few ticks.
        keys: a terminal's discard keys (a person watching drops the latest demo), or None.
        observer: called on the writer thread with each tick (a live view, a learner's demo clock).
        opened: told the growing file's path (`NAME.mcap.part`) before the first tick.

    Returns:
        The file written and its counts. A KeyboardInterrupt ends the session early: what was captured is
        still finished into a complete file, and `interrupted` is True.

    Raises:
        RecorderError: the output cannot be written.
        RobotError: a bad workspace file or sim setting.
    """
    task = load_task(config.task)
    workspace = task_workspace(task, config.workspace)
    try:
        config.out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecorderError(f"cannot create output directory {config.out_dir}: {err.strerror}") from None
    started = datetime.now(UTC)
    session_id = uuid.uuid4().hex
    start_ns = time.time_ns()
    sim_config = SimConfig(camera_width=config.camera_size, camera_height=config.camera_size)
    ticks_total = round(config.minutes * 60.0 * sim_config.rate_hz)
    with SimRobot(sim_config, start_ns=start_ns, task=task) as sim:
        teacher = ScriptedTeacher(sim, workspace, task.goal, task.teacher_config(config.teacher), seed=config.seed)
        path = config.out_dir / session_filename("teleop", started, session_id)
        metadata = {SESSION_METADATA: _session_metadata(config, sim, teacher, session_id, started)}
        attachments = [("world.xml", "application/xml", sim.mjcf.encode())]
        source = DiscardingSource(TeacherSource(teacher), path, session_id, keys)
        varied = sim.scene is not None
        done = run_session(
            sim,
            source,
            workspace,
            path,
            (*SIM_TELEOP_TOPICS, SCENE) if varied else SIM_TELEOP_TOPICS,
            metadata,
            LoopConfig(ticks_total, realtime=config.realtime, speed=config.speed),
            attachments=attachments,
            compression=config.compression,
            jpeg_quality=config.jpeg_quality,
            cup=lambda: sim_cup(sim),
            progress=progress,
            summary=lambda _: {
                "demos": str(teacher.demos_started),
                "demos_reached_goal": str(teacher.demos_succeeded),
            },
            scene=scene_json(lambda: teacher.scene) if varied else None,
            observer=observer,
            opened=opened,
        )
    rate = sim_config.rate_hz
    return RecordResult(
        path,
        done.frames,
        teacher.demos_started,
        done.stats.recorded_ticks / rate,
        done.frames / rate,
        done.stats.interrupted,
        tuple(source.discarded),
        done.stats,
    )
