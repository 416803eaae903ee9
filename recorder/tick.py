"""One control tick as the recorder sees it, and the thread that encodes and writes ticks.

The control loop hands each tick to `TickWriter.put`; JPEG encoding, CDR serialisation and writing run on the
writer's own thread, fed through a short bounded queue, so the two cores overlap and no tick is ever dropped
(the loop waits for the writer instead).
"""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable, Mapping
from typing import NamedTuple, Protocol

import numpy as np

from demotape.robot import Event, JointState, Pose, RobotError, Twist
from demotape.robot.jpeg import jpeg_encode
from demotape.robot.task.rig import CameraSpec
from demotape.robot.types import CameraFrame, WrenchSample

from . import ros2
from .errors import RecorderError
from .topics import (
    BASE_FRAME,
    CAMERA_FRAME,
    EE_FRAME,
    EE_POSE,
    EVENTS,
    GRIPPER_COMMAND,
    GRIPPER_JOINT,
    GRIPPER_STATE,
    IMAGE,
    INTERVENTION,
    JOINT_STATES,
    POLICY_TWIST,
    RECORDING,
    ROBOT_TWIST,
    SAFETY_TWIST,
    SCENE,
    TARGET_POSE,
    TELEOP_TWIST,
    WRENCH,
    WRENCH_FRAME,
    camera_image,
    camera_info,
    camera_optical_frame,
)
from .writer import SessionWriter

_QUEUE_TICKS = 6  # ~0.2 s at 30 Hz: bounds what a crash can lose beyond the writer's own flush interval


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
    target: tuple[float, ...] | None  # sim only: the task target as imaged: (x, y, z) or with its quaternion after
    policy: Twist | None = None  # deployment sessions: the network's output
    image_stamp: int | None = None  # the frame's capture time when it is not the tick's (a late camera)
    intervention: bool | None = None  # deployment sessions: the operator has taken over
    events: tuple[Event, ...] = ()
    jpeg: bytes | None = None  # the camera's own JPEG of `image`, recorded as is (no decode and re-encode)
    scene: str | None = None  # a varied sim scene: the scene as imaged, JSON (recorded on /scene at each change)
    wrench: tuple[WrenchSample, ...] = ()  # the force/torque samples since the last tick (/wrench, each stamped)
    cameras: Mapping[str, CameraFrame] = {}  # the other cameras' new frames this tick, by camera name
    gripper_command: float | None = None  # a gripper's command this tick, 0 open to 1 closed
    gripper_opening: float | None = None  # and its measured opening [m]


# Called on the writer thread after each tick is written, with the tick and its JPEG bytes (None when the
# tick has no new frame): how a live view sees the session without slowing the control loop.
TickObserver = Callable[[Tick, bytes | None], None]


class TickSink(Protocol):
    """Where the loop hands its ticks (`TickWriter`, or `DroppedTicks` for a loop that records nothing), and
    what encodes a frame as the session records it."""

    jpeg_quality: int

    def encode(self, image: np.ndarray) -> bytes:
        """A frame as this session records it: JPEG bytes at its quality."""
        ...

    def put(self, tick: Tick) -> None:
        """Takes one tick."""
        ...


class DroppedTicks:
    """A sink that records nothing but encodes frames as a session at `jpeg_quality` would: a stepped loop run
    without a session file (a Gymnasium env without `record_to`) still shows its source the frames a recorded
    one does, so its ticks are the recorded loop's."""

    def __init__(self, jpeg_quality: int) -> None:
        self.jpeg_quality = jpeg_quality

    def encode(self, image: np.ndarray) -> bytes:
        """A frame as a session at this quality records it."""
        try:
            return jpeg_encode(image, self.jpeg_quality)
        except RobotError as err:
            raise RecorderError(str(err)) from None

    def put(self, tick: Tick) -> None:
        """Drops the tick."""


class TickWriter:
    """Encodes and writes ticks on its own thread; errors surface in the control loop (`put`, `join`).

    Args:
        writer: the session file.
        jpeg_quality: JPEG quality of the camera topic.
        observer: called on the writer thread after each tick (a live view); its errors are reported once
            and then it is dropped: a failing view never stops a recording.
        cameras: the robot's cameras other than the wrist camera (their sizes and intrinsics go on each
            frame's camera_info), by name.
    """

    def __init__(
        self,
        writer: SessionWriter,
        jpeg_quality: int,
        observer: TickObserver | None = None,
        cameras: Mapping[str, CameraSpec] | None = None,
    ) -> None:
        self._writer = writer
        self._cameras = {
            name: (camera_image(name).name, camera_info(name).name, spec) for name, spec in (cameras or {}).items()
        }
        self.jpeg_quality = jpeg_quality
        self._queue: queue.Queue[Tick | None] = queue.Queue(maxsize=_QUEUE_TICKS)
        self._observer = observer
        self.observer_error: BaseException | None = None
        self._button: bool | None = None
        self._intervention: bool | None = None
        self._target: tuple[float, ...] | None = None
        self._scene: str | None = None
        self._last_button_ns = self._last_target_ns = self._last_intervention_ns = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="demotape-writer", daemon=True)
        self._thread.start()

    def encode(self, image: np.ndarray) -> bytes:
        """A frame as this session records it: JPEG bytes at its quality."""
        try:
            return jpeg_encode(image, self.jpeg_quality)
        except RobotError as err:
            raise RecorderError(str(err)) from None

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
        jpeg: bytes | None = None
        if t.image is not None:
            jpeg = t.jpeg if t.jpeg is not None else self.encode(t.image)
            si = s if t.image_stamp is None else t.image_stamp
            w.write(IMAGE.name, si, ros2.compressed_image(si, CAMERA_FRAME, jpeg))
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
        if t.intervention is not None and (
            t.intervention != self._intervention or s - self._last_intervention_ns >= 1_000_000_000
        ):
            w.write(INTERVENTION.name, s, ros2.bool_msg(t.intervention))
            self._intervention, self._last_intervention_ns = t.intervention, s
        for event in t.events:
            w.write(EVENTS.name, s, ros2.string_msg(json.dumps({"kind": event.kind, "message": event.message})))
        if t.target is not None and (t.target != self._target or s - self._last_target_ns >= 1_000_000_000):
            target = Pose(*t.target) if len(t.target) == 7 else Pose(*t.target, 0.0, 0.0, 0.0, 1.0)
            w.write(TARGET_POSE.name, s, ros2.pose_stamped(s, BASE_FRAME, target))
            self._target, self._last_target_ns = t.target, s
        if t.scene is not None and t.scene != self._scene:
            w.write(SCENE.name, s, ros2.string_msg(t.scene))
            self._scene = t.scene
        self._write_sensors(t)
        if self._observer is not None:
            try:
                self._observer(t, jpeg)
            except Exception as err:  # a broken view must not cost the recording
                self.observer_error, self._observer = err, None

    def _write_sensors(self, t: Tick) -> None:
        """The tick's wrench samples, the other cameras' new frames with their intrinsics, and the gripper."""
        w, s = self._writer, t.stamp
        for sample in t.wrench:
            w.write(WRENCH.name, sample.stamp_ns, ros2.wrench_stamped(sample.stamp_ns, WRENCH_FRAME, sample.wrench))
        for name, frame in t.cameras.items():
            try:
                image_topic, info_topic, spec = self._cameras[name]
            except KeyError:
                raise RecorderError(f"a frame of camera {name!r}, which the session does not have") from None
            jpeg = frame.jpeg if frame.jpeg is not None else self.encode(frame.image)
            optical = camera_optical_frame(name)
            w.write(image_topic, frame.stamp_ns, ros2.compressed_image(frame.stamp_ns, optical, jpeg))
            info = ros2.camera_info_msg(frame.stamp_ns, optical, spec.width, spec.height, spec.intrinsics())
            w.write(info_topic, frame.stamp_ns, info)
        if t.gripper_command is not None:
            w.write(GRIPPER_COMMAND.name, s, ros2.float64_msg(t.gripper_command))
        if t.gripper_opening is not None:
            w.write(GRIPPER_STATE.name, s, ros2.named_joint(s, GRIPPER_JOINT, t.gripper_opening))
