"""One session file assembled in one place: its identity, its name, its topics, its metadata and, in the sim, its
world and the target's pose, for every kind of session (`record`, `teleop`, `deploy`; sim or real arm).

A caller opens a plan (`SessionPlan.new`: the output folder made, a session id, the start time), builds its
robot (a sim's clock starts at the plan's `start_ns`), completes the plan for that robot (`for_sim`,
`for_robot`), adds its stage's metadata keys (`with_metadata`) and runs it (`run`: one `run_session`), or opens
it around a loop it steps itself (`open`: a `SessionRun`).
"""

from __future__ import annotations

import json
import math
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any, Literal

from demotape._version import __version__
from demotape.robot import (
    Command,
    CommandSource,
    GoalSpec,
    Observation,
    Robot,
    Scene,
    SimRobot,
    Task,
    Workspace,
    load_task,
    load_workspace,
)

from .errors import RecorderError
from .loop import LoopConfig, LoopStats
from .session_run import SessionOutcome, SessionRun, run_session
from .tick import TickObserver
from .topics import (
    DEFAULT_JPEG_QUALITY,
    DEPLOY_TOPICS,
    SCENE,
    SESSION_METADATA,
    TARGET_POSE,
    TELEOP_TOPICS,
    WRENCH,
    WRENCH_FRAME,
    TopicSpec,
    camera_image,
    camera_optical_frame,
    sensor_topics,
)

# 2: the optional sensor topics (other cameras, /wrench, the gripper) and their metadata keys; a version-1 file
# is a version-2 file without them (docs/format.md, "Versions").
FORMAT_VERSION = 2

# A session's topics by its kind (the `kind` key): a sim session adds the cup pose and, varied, /scene.
KIND_TOPICS: dict[str, tuple[TopicSpec, ...]] = {"teleop": TELEOP_TOPICS, "deploy": DEPLOY_TOPICS}


def session_filename(kind: str, started: datetime, session_id: str) -> str:
    """`KIND-YYYYmmddTHHMMSSZ-ID8.mcap`: sorts by start time, unique per session."""
    return f"{kind}-{started.strftime('%Y%m%dT%H%M%SZ')}-{session_id[:8]}.mcap"


def sim_target(sim: SimRobot) -> tuple[float, ...]:
    """The task target's pose as a plain tuple (what /world/cup_pose records): its position [m], and where it
    is turned about the vertical, its quaternion (x, y, z, w) after it."""
    x, y, z = (float(v) for v in sim.target_position())
    yaw = sim.target_yaw()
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


def robot_sensors(robot: Any) -> tuple[tuple[TopicSpec, ...], dict[str, str]]:
    """The topics and `demotape.session` keys of a robot's sensors beyond the wrist camera (docs/format.md):
    its other cameras (`cameras`), its wrist force/torque sensor (`has_wrench`) and its gripper (`has_gripper`),
    each an optional attribute of the robot; ((), {}) for a robot with none."""
    cameras = tuple(getattr(robot, "cameras", ()))
    wrench, gripper = bool(getattr(robot, "has_wrench", False)), bool(getattr(robot, "has_gripper", False))
    meta: dict[str, str] = {}
    if cameras:
        meta["cameras"] = json.dumps(
            [
                {
                    **c.to_dict(),
                    "topic": camera_image(c.name).name,
                    "frame_id": camera_optical_frame(c.name),
                    "optical_quat_xyzw": list(c.optical_quat_xyzw()),
                }
                for c in cameras
            ]
        )
    if wrench:
        spec = getattr(robot, "wrench_spec", None)
        meta["wrench"] = json.dumps(
            {"topic": WRENCH.name, "frame_id": WRENCH_FRAME, **({} if spec is None else spec.to_dict())}
        )
    return sensor_topics(tuple(c.name for c in cameras), wrench, gripper), meta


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
    if sim.task.dynamic:
        meta["physics"] = sim.task.physics
    if sim.task.tool is not None:
        meta["tool"] = json.dumps(sim.task.tool.to_dict())
    return meta | robot_sensors(sim)[1]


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
        **robot_sensors(robot)[1],
    }
    for key in ("width", "height", "fovy_deg"):
        if camera.get(key) is not None:
            meta[f"camera_{key}"] = str(camera[key])
    return meta


@dataclass(frozen=True)
class SessionPlan:
    """One session file before it is recorded: what every kind of session assembles the same way.

    Attributes:
        kind: the session's kind ("teleop" or "deploy"), its `kind` key and its file name's start.
        path: the session file, `KIND-YYYYmmddTHHMMSSZ-ID8.mcap` in the output folder.
        session_id: 32 hex digits, unique per session (the edits sidecar is keyed to it).
        started: when the session started (UTC, to the microsecond): its `started_at` key.
        start_ns: the same instant [ns since the UNIX epoch]: where a sim's session clock starts.
        topics: the session's topics: its kind's, then for a sim the cup pose and, in a varied scene, /scene.
        metadata: the `demotape.session` keys.
        attachments: (name, media type, bytes): a sim's world (`world.xml`, its MJCF).
        cup: the target's pose as imaged, asked once a tick (sim only: /world/cup_pose).
        scene: the scene shown as /scene JSON, asked once a tick (a varied sim scene only).
    """

    kind: str
    path: Path
    session_id: str
    started: datetime
    start_ns: int
    topics: tuple[TopicSpec, ...] = ()
    metadata: Mapping[str, str] = field(default_factory=dict)
    attachments: tuple[tuple[str, str, bytes], ...] = ()
    target: Callable[[], tuple[float, ...]] | None = None
    scene: Callable[[], str | None] | None = None

    @classmethod
    def new(cls, out_dir: Path, kind: str) -> SessionPlan:
        """A new session of `kind` in `out_dir` (made where missing), starting now.

        Raises:
            RecorderError: an unknown kind, or an output folder that cannot be made.
        """
        if kind not in KIND_TOPICS:
            raise RecorderError(f"unknown session kind {kind!r} (known: {', '.join(KIND_TOPICS)})")
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RecorderError(f"cannot create output directory {out_dir}: {err.strerror}") from None
        start_ns = time.time_ns()
        seconds, ns = divmod(start_ns, 10**9)
        started = datetime.fromtimestamp(seconds, UTC) + timedelta(microseconds=ns // 1000)
        session_id = uuid.uuid4().hex
        path = out_dir / session_filename(kind, started, session_id)
        return cls(kind, path, session_id, started, start_ns, KIND_TOPICS[kind])

    def for_sim(self, sim: SimRobot, workspace: Workspace, seed: int = 0) -> SessionPlan:
        """The plan for a sim session: the sim's metadata keys (its task's goal, `seed` the session's seed),
        its world attached, the target's pose recorded, and /scene where the sim shows a varied scene."""
        varied = sim.scene is not None  # a varied task or a deployment condition: what it shows is on /scene
        return replace(
            self,
            topics=(*KIND_TOPICS[self.kind], TARGET_POSE, *((SCENE,) if varied else ()), *robot_sensors(sim)[0]),
            metadata=sim_session_metadata(
                self.kind, sim, self.session_id, self.started, seed, workspace, sim.task.goal
            ),
            attachments=(("world.xml", "application/xml", sim.mjcf.encode()),),
            target=lambda: sim_target(sim),
            scene=scene_json(lambda: sim.scene) if varied else None,
        )

    def for_robot(self, robot: Robot, workspace: Workspace, task: Task | None = None) -> SessionPlan:
        """The plan for a session on a robot other than the sim: the backend's metadata keys, no world, no
        target pose (only the sim knows it)."""
        meta = robot_session_metadata(self.kind, robot, self.session_id, self.started, workspace, task)
        return replace(self, topics=(*KIND_TOPICS[self.kind], *robot_sensors(robot)[0]), metadata=meta)

    def with_metadata(self, **keys: str) -> SessionPlan:
        """The plan with the stage's own `demotape.session` keys added (JSON strings: its config, ...)."""
        return replace(self, metadata={**self.metadata, **keys})

    def open(
        self,
        robot: Robot,
        source: CommandSource,
        workspace: Workspace,
        loop: LoopConfig,
        *,
        jpeg_quality: int = DEFAULT_JPEG_QUALITY,
        until: Callable[[Observation, Command], bool] | None = None,
    ) -> SessionRun:
        """The session's file around a loop its caller steps (`SessionRun`: enter it, step its `loop`, then
        `finish` it): what `run` records, one tick at a time."""
        return SessionRun(
            robot,
            source,
            workspace,
            self.path,
            self.topics,
            {SESSION_METADATA: dict(self.metadata)},
            loop,
            attachments=self.attachments,
            jpeg_quality=jpeg_quality,
            target=self.target,
            until=until,
            scene=self.scene,
        )

    def run(
        self,
        robot: Robot,
        source: CommandSource,
        workspace: Workspace,
        loop: LoopConfig,
        *,
        compression: Literal["zstd", "lz4", "none"] = "zstd",
        jpeg_quality: int = DEFAULT_JPEG_QUALITY,
        observer: TickObserver | None = None,
        until: Callable[[Observation, Command], bool] | None = None,
        progress: Callable[[int, int], None] | None = None,
        summary: Callable[[LoopStats], Mapping[str, str]] | None = None,
        opened: Callable[[Path], None] | None = None,
    ) -> SessionOutcome:
        """Records the session: one `run_session` of `robot` driven by `source` into `path` (see there for the
        options)."""
        return run_session(
            robot,
            source,
            workspace,
            self.path,
            self.topics,
            {SESSION_METADATA: dict(self.metadata)},
            loop,
            attachments=self.attachments,
            compression=compression,
            jpeg_quality=jpeg_quality,
            observer=observer,
            target=self.target,
            until=until,
            progress=progress,
            summary=summary,
            scene=self.scene,
            opened=opened,
        )
