"""Recording a scripted-teacher teleop session in the sim: one session, one MCAP file.

The control loop (render, teacher, safety, IK) runs on the calling thread; JPEG encoding, CDR serialisation
and writing run on a second thread, fed through a short bounded queue, so the two cores overlap and no tick
is ever dropped (the loop waits for the writer instead).
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, NamedTuple

import cv2
import numpy as np

from demotape._version import __version__
from demotape.robot import (
    GoalSpec,
    JointState,
    Pose,
    ScriptedTeacher,
    SimConfig,
    SimRobot,
    TeacherConfig,
    Twist,
    load_workspace,
)

from . import ros2
from .errors import RecorderError
from .topics import (
    BASE_FRAME,
    CAMERA_FRAME,
    CUP_POSE,
    EE_FRAME,
    EE_POSE,
    IMAGE,
    JOINT_STATES,
    POLICY_TWIST,
    RECORDING,
    ROBOT_TWIST,
    SAFETY_TWIST,
    SIM_TELEOP_TOPICS,
    TELEOP_TWIST,
)
from .writer import SessionWriter

FORMAT_VERSION = 1
SESSION_METADATA = "demotape.session"
SUMMARY_METADATA = "demotape.summary"
_QUEUE_TICKS = 6  # ~0.2 s at 30 Hz: bounds what a crash can lose beyond the writer's own flush interval


@dataclass(frozen=True)
class RecordConfig:
    """Settings of `demotape record`.

    Attributes:
        out_dir: directory the session file goes to (created if missing).
        minutes: session length on the session clock [min].
        seed: seeds the teacher (and so the whole session).
        camera_size: square camera image size [px].
        jpeg_quality: JPEG quality of the camera topic (1-100).
        realtime: pace the sim to the wall clock, as hardware runs (otherwise as fast as it can).
        workspace: safety workspace TOML file; None is the default for the cup scene.
        compression: MCAP chunk compression, "zstd", "lz4" or "none".
        task: task name stored in the metadata.
        teacher: the scripted teacher's settings.
    """

    out_dir: Path
    minutes: float = 2.0
    seed: int = 0
    camera_size: int = 224
    jpeg_quality: int = 90
    realtime: bool = False
    workspace: Path | None = None
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    task: str = "cup"
    teacher: TeacherConfig = field(default_factory=TeacherConfig)

    def __post_init__(self) -> None:
        if not (self.minutes > 0 and math.isfinite(self.minutes)):
            raise RecorderError(f"RecordConfig.minutes must be > 0, got {self.minutes}")
        if not 16 <= self.camera_size <= 4096:
            raise RecorderError(f"RecordConfig.camera_size must be in [16, 4096] px, got {self.camera_size}")
        if not 1 <= self.jpeg_quality <= 100:
            raise RecorderError(f"RecordConfig.jpeg_quality must be in [1, 100], got {self.jpeg_quality}")
        if self.compression not in ("zstd", "lz4", "none"):
            raise RecorderError(f"RecordConfig.compression must be zstd, lz4 or none, got {self.compression!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        d = asdict(self)
        d["out_dir"] = str(self.out_dir)
        d["workspace"] = None if self.workspace is None else str(self.workspace)
        return d


class RecordResult(NamedTuple):
    """What a recording produced."""

    path: Path
    frames: int
    demos: int
    recorded_s: float
    duration_s: float
    interrupted: bool


class Tick(NamedTuple):
    """Everything captured and commanded at one control tick (stamps on the session clock [ns])."""

    stamp: int
    image: np.ndarray | None  # None: no new camera frame this tick (a stalled camera in deployment)
    pose: Pose
    joints: JointState
    teleop: Twist
    safety: Twist
    applied: Twist
    recording: bool
    cup: tuple[float, float, float]
    policy: Twist | None = None  # deployment sessions: the network's output
    image_stamp: int | None = None  # the frame's capture time when it is not the tick's (a late camera)


def session_filename(kind: str, started: datetime, session_id: str) -> str:
    """`KIND-YYYYmmddTHHMMSSZ-ID8.mcap`: sorts by start time, unique per session."""
    return f"{kind}-{started.strftime('%Y%m%dT%H%M%SZ')}-{session_id[:8]}.mcap"


class TickWriter:
    """Encodes and writes ticks on its own thread; errors surface in the control loop (`put`, `join`)."""

    def __init__(self, writer: SessionWriter, jpeg_quality: int) -> None:
        self._writer = writer
        self._jpeg = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]
        self._queue: queue.Queue[Tick | None] = queue.Queue(maxsize=_QUEUE_TICKS)
        self._button: bool | None = None
        self._cup: tuple[float, float, float] | None = None
        self._last_button_ns = self._last_cup_ns = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="demotape-writer", daemon=True)
        self._thread.start()

    def put(self, tick: Tick) -> None:
        while True:
            if self.error is not None:
                raise RecorderError(f"writing {self._writer.part_path} failed: {self.error}") from self.error
            try:
                self._queue.put(tick, timeout=0.5)
                return
            except queue.Full:
                continue

    def join(self) -> None:
        self._queue.put(None)
        self._thread.join()
        if self.error is not None:
            raise RecorderError(f"writing {self._writer.part_path} failed: {self.error}") from self.error

    def _run(self) -> None:
        try:
            while (tick := self._queue.get()) is not None:
                self._write(tick)
        except BaseException as err:  # handed to the control thread, which raises it
            self.error = err
            while self._queue.get() is not None:  # unblock the producer until it notices
                pass

    def _write(self, t: Tick) -> None:
        w, s = self._writer, t.stamp
        if t.image is not None:
            ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(t.image, cv2.COLOR_RGB2BGR), self._jpeg)
            if not ok:
                raise RecorderError("JPEG encoding failed")
            si = s if t.image_stamp is None else t.image_stamp
            w.write(IMAGE.name, si, ros2.compressed_image(si, CAMERA_FRAME, jpeg.tobytes()))
        w.write(TELEOP_TWIST.name, s, ros2.twist_stamped(s, EE_FRAME, t.teleop))
        w.write(SAFETY_TWIST.name, s, ros2.twist_stamped(s, EE_FRAME, t.safety))
        w.write(ROBOT_TWIST.name, s, ros2.twist_stamped(s, EE_FRAME, t.applied))
        if t.policy is not None:
            w.write(POLICY_TWIST.name, s, ros2.twist_stamped(s, EE_FRAME, t.policy))
        w.write(EE_POSE.name, s, ros2.pose_stamped(s, BASE_FRAME, t.pose))
        w.write(JOINT_STATES.name, s, ros2.joint_state(s, t.joints))
        if t.recording != self._button or s - self._last_button_ns >= 1_000_000_000:
            w.write(RECORDING.name, s, ros2.bool_msg(t.recording))
            self._button, self._last_button_ns = t.recording, s
        if t.cup != self._cup or s - self._last_cup_ns >= 1_000_000_000:
            w.write(CUP_POSE.name, s, ros2.pose_stamped(s, BASE_FRAME, Pose(*t.cup, 0.0, 0.0, 0.0, 1.0)))
            self._cup, self._last_cup_ns = t.cup, s


def sim_session_metadata(
    kind: str, sim: SimRobot, session_id: str, started: datetime, seed: int, workspace: Any, goal: GoalSpec
) -> dict[str, str]:
    """The `demotape.session` keys every sim session carries (docs/format.md), as MCAP metadata strings.

    Stage-specific keys (the teacher and record config, or the deploy config and policy) are added by the
    caller.
    """
    rate = sim.rate_hz
    return {
        "format_version": str(FORMAT_VERSION),
        "session_id": session_id,
        "kind": kind,
        "task": "cup",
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


def _session_metadata(
    config: RecordConfig, sim: SimRobot, teacher: ScriptedTeacher, session_id: str, started: datetime
) -> dict[str, str]:
    meta = sim_session_metadata("teleop", sim, session_id, started, config.seed, teacher.workspace, teacher.goal)
    meta.update(
        task=config.task, teacher=json.dumps(teacher.config.to_dict()), record_config=json.dumps(config.to_dict())
    )
    return meta


def record_session(config: RecordConfig, progress: Callable[[int, int], None] | None = None) -> RecordResult:
    """Records one scripted-teacher teleop session in the sim.

    Args:
        config: what to record.
        progress: called as progress(ticks_done, ticks_total) every few ticks.

    Returns:
        The file written and its counts. A KeyboardInterrupt ends the session early: what was captured is
        still finished into a complete file, and `interrupted` is True.

    Raises:
        RecorderError: the output cannot be written.
        RobotError: a bad workspace file or sim setting.
    """
    workspace = load_workspace(config.workspace)
    try:
        config.out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecorderError(f"cannot create output directory {config.out_dir}: {err.strerror}") from None
    started = datetime.now(UTC)
    session_id = uuid.uuid4().hex
    start_ns = time.time_ns()
    sim_config = SimConfig(camera_width=config.camera_size, camera_height=config.camera_size)
    ticks_total = round(config.minutes * 60.0 * sim_config.rate_hz)
    with SimRobot(sim_config, start_ns=start_ns) as sim:
        teacher = ScriptedTeacher(sim, workspace, GoalSpec(), config.teacher, seed=config.seed)
        path = config.out_dir / session_filename("teleop", started, session_id)
        metadata = {SESSION_METADATA: _session_metadata(config, sim, teacher, session_id, started)}
        attachments = [("world.xml", "application/xml", sim.mjcf.encode())]
        with SessionWriter(path, SIM_TELEOP_TOPICS, metadata, attachments, compression=config.compression) as w:
            ticks, recorded, interrupted = 0, 0, False
            pipe = TickWriter(w, config.jpeg_quality)
            try:
                for ticks in range(1, ticks_total + 1):
                    obs = sim.observe()
                    cx, cy, cz = (float(v) for v in sim.cup_position())  # as imaged, before the teacher acts
                    action = teacher.act(obs)
                    safety = workspace.safety_twist(obs.ee_pose)
                    applied = sim.command(action.twist + action.disturbance + safety)
                    pipe.put(
                        Tick(
                            obs.stamp_ns,
                            obs.image,
                            obs.ee_pose,
                            obs.joints,
                            action.twist,
                            safety,
                            applied,
                            action.recording,
                            (cx, cy, cz),
                        )
                    )
                    recorded += action.recording
                    if config.realtime:
                        # Session clock = wall clock, as on hardware: wait for the next tick's stamp.
                        time.sleep(max(0.0, (sim.now_ns() - time.time_ns()) / 1e9))
                    if progress is not None and (ticks % 30 == 0 or ticks == ticks_total):
                        progress(ticks, ticks_total)
            except KeyboardInterrupt:
                interrupted = True
            pipe.join()
            summary = {
                "frames": str(w.counts[IMAGE.name]),
                "demos": str(teacher.demos_started),
                "demos_reached_goal": str(teacher.demos_succeeded),
                "recorded_s": f"{recorded / sim.rate_hz:.3f}",
                "duration_s": f"{w.counts[IMAGE.name] / sim.rate_hz:.3f}",
                "ended": "interrupted" if interrupted else "complete",
            }
            w.add_metadata(SUMMARY_METADATA, summary)
    return RecordResult(
        path,
        w.counts[IMAGE.name],
        teacher.demos_started,
        recorded / sim.rate_hz,
        w.counts[IMAGE.name] / sim.rate_hz,
        interrupted,
    )
