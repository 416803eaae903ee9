"""A demotape session read into arrays for viewing and replay (any ROS 2 MCAP with the session's topics)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from demotape.recorder import RecorderError, read_session, topics
from demotape.recorder.demos import demo_at, demo_intervals
from demotape.recorder.edits import DemoEdits, apply_edits
from demotape.recorder.read import SessionRead, TopicRead

from .errors import PlayerError

# The twist sources by the registry's label: teleop, safety, applied, policy.
TWIST_TOPICS = {spec.label: spec.name for spec in topics.TWISTS}
# The sensors beyond the wrist camera read in the first pass (docs/format.md, format version 2); the other
# cameras' intrinsics are collected by type, since their topic names carry the camera's name.
_SENSORS = (topics.WRENCH, topics.GRIPPER_COMMAND, topics.GRIPPER_STATE)
_CAMERA_INFO_TYPES = topics.camera_info("any").types


@dataclass
class Series:
    """Stamps [ns, session clock] and values (N x k) of one topic, sorted by stamp."""

    stamps: npt.NDArray[np.int64]
    values: npt.NDArray[np.float64]


@dataclass
class CameraData:
    """A camera other than the wrist camera, as recorded (`/camera/NAME/...`, docs/format.md).

    Attributes:
        name: the camera's name.
        stamps: its frames' capture times [ns, session clock].
        images: their JPEG bytes.
        info: Series of its camera_info rows (width, height, fx, fy, cx, cy) [px], or None.
        spec: its entry of the session's `cameras` metadata (`mount`, `position`, `optical_quat_xyzw`, ...), or
            None where the file does not say where the camera is.
    """

    name: str
    stamps: npt.NDArray[np.int64]
    images: list[bytes]
    info: Series | None = None
    spec: dict[str, Any] | None = None


@dataclass
class SessionData:
    """What the player needs of a session.

    Attributes:
        image_stamps: capture times [ns] of the camera frames.
        images: their JPEG bytes.
        twists: source name (teleop, safety, applied, policy) -> Series of (vx, vy, vz, wx, wy, wz).
        ee_pose: Series of (x, y, z, qx, qy, qz, qw), base frame.
        cup: Series of the task's target positions (x, y, z) (the cup task's cup; /world/cup_pose), or None.
        button: Series of the record button (0/1), or None.
        metadata: the `demotape.session` record (JSON values decoded), {} for foreign files.
        summary: the `demotape.summary` record, {} for crashed and foreign files.
        joints: Series of the six joint positions [rad] in UR order, or None.
        edits: the session's demo edits (its sidecar, docs/format.md), applied by `demo_index`.
        target_quat: Series of the target's orientations (qx, qy, qz, qw) beside `target`, or None.
        cameras: the cameras other than the wrist camera, by name ({} for a session with none).
        wrench: Series of the wrist wrench samples (fx, fy, fz, tx, ty, tz) [N, N m], tool frame, or None.
        gripper_command: Series of the gripper's command (0 open to 1 closed), or None.
        gripper_opening: Series of the gripper's measured opening [m], or None.
    """

    path: Path
    image_stamps: npt.NDArray[np.int64]
    images: list[bytes]
    twists: dict[str, Series]
    ee_pose: Series | None
    target: Series | None
    button: Series | None
    metadata: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, str] = field(default_factory=dict)
    joints: Series | None = None
    edits: DemoEdits = field(default_factory=DemoEdits)
    target_quat: Series | None = None
    cameras: dict[str, CameraData] = field(default_factory=dict)
    wrench: Series | None = None
    gripper_command: Series | None = None
    gripper_opening: Series | None = None

    @property
    def session_id(self) -> str:
        """The session id (the file name for foreign files)."""
        return str(self.metadata.get("session_id", self.path.stem))

    def demo_intervals(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Each demo's [start, end) [ns] as recorded (empty without a button)."""
        if self.button is None:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        end = int(self.image_stamps[-1]) if len(self.image_stamps) else 0
        return demo_intervals(self.button.stamps, self.button.values[:, 0] > 0.5, end)

    def demo_index(self, edited: bool = True) -> npt.NDArray[np.int64]:
        """Per image: its demo number (0, 1, ...) or -1 while the button is off (every frame is demo 0 without
        a button); with `edited`, -1 also where the session's edits drop or trim the frame away."""
        if self.button is None:
            return np.zeros(len(self.image_stamps), dtype=np.int64)
        demo = demo_at(self.image_stamps, self.button.stamps, self.button.values[:, 0] > 0.5)
        if not edited or not self.edits:
            return demo
        return apply_edits(self.image_stamps, demo, self.demo_intervals()[0], self.edits)


def _series(read: TopicRead, columns: slice = slice(None)) -> Series | None:
    return Series(read.stamps, read.values[:, columns]) if len(read) else None


def load_session(path: str | Path, joints: bool = True) -> SessionData:
    """Reads a session MCAP (truncated files too: what is complete); `joints=False` skips the joint states.

    Raises:
        PlayerError: not readable, or no camera images.
    """
    path = Path(path)
    # Each topic is read only with the types the registry gives it; a foreign type on a known name is skipped.
    specs = [topics.IMAGE, topics.EE_POSE, topics.RECORDING, topics.TARGET_POSE, *topics.TWISTS, *_SENSORS]
    try:
        rec = read_session(
            path, (*specs, topics.JOINT_STATES) if joints else specs, bad="raise", by_type=_CAMERA_INFO_TYPES
        )
    except RecorderError as err:
        raise PlayerError(str(err)) from err
    images = rec.topics[topics.IMAGE.name]
    if not len(images):
        found = f" (it carries {images.foreign}, not {topics.IMAGE.msgtype})" if images.foreign else ""
        raise PlayerError(f"{path} has no images on {topics.IMAGE.name}{found}")
    metadata = rec.metadata
    edits = DemoEdits()
    if metadata.get("session_id"):
        try:
            log = rec.edit_log()
        except RecorderError as err:
            raise PlayerError(str(err)) from err
        edits = log.state() if log is not None else edits
    target = rec.topics[topics.TARGET_POSE.name]
    return SessionData(
        path=path,
        image_stamps=images.stamps,
        images=list(images.payloads),
        twists={spec.label: s for spec in topics.TWISTS if (s := _series(rec.topics[spec.name])) is not None},
        ee_pose=_series(rec.topics[topics.EE_POSE.name]),
        target=_series(target, slice(0, 3)),
        button=_series(rec.topics[topics.RECORDING.name]),
        metadata=metadata,
        summary=rec.summary,
        joints=_series(rec.topics[topics.JOINT_STATES.name]) if joints else None,
        edits=edits,
        target_quat=_series(target, slice(3, None)),
        cameras=_cameras(path, rec),
        wrench=_series(rec.topics[topics.WRENCH.name]),
        gripper_command=_series(rec.topics[topics.GRIPPER_COMMAND.name]),
        gripper_opening=_series(rec.topics[topics.GRIPPER_STATE.name]),
    )


def _camera_specs(metadata: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The session's `cameras` metadata by camera name ({} where it has none or it does not read)."""
    cameras = metadata.get("cameras")
    if not isinstance(cameras, list):
        return {}
    return {str(c["name"]): c for c in cameras if isinstance(c, dict) and isinstance(c.get("name"), str)}


def _cameras(path: Path, rec: SessionRead) -> dict[str, CameraData]:
    """The other cameras a session has: those its metadata names and those with a camera_info topic. Their
    images are read in a second pass, only for a session that has such cameras (the first pass cannot know
    the topic names before the metadata)."""
    specs = _camera_specs(rec.metadata)
    names = sorted({*specs, *(n for t in rec.raw if (n := topics.camera_of(t)) is not None)})
    if not names:
        return {}
    try:
        images = read_session(path, [topics.camera_image(n) for n in names], bad="raise").topics
        infos = {n: rec.read(topics.camera_info(n).name, topics.camera_info(n), bad="raise") for n in names}
    except RecorderError as err:
        raise PlayerError(str(err)) from err
    out = {}
    for n in names:
        frames = images[topics.camera_image(n).name]
        out[n] = CameraData(n, frames.stamps, list(frames.payloads), _series(infos[n]), specs.get(n))
    return out


def decode_rgb(jpegs: list[bytes]) -> list[npt.NDArray[np.uint8]]:
    """JPEG bytes -> HxWx3 uint8 RGB images (what a Policy takes), through the frame codec (`robot.jpeg`)."""
    from demotape.robot import RobotError
    from demotape.robot.jpeg import jpeg_decode

    try:
        return [np.asarray(jpeg_decode(jpeg), dtype=np.uint8) for jpeg in jpegs]
    except RobotError:
        raise PlayerError("a camera frame is not a decodable JPEG") from None


def policy_outputs(
    policy: Any, session: SessionData, frames: npt.NDArray[np.int64] | None = None, batch: int = 64
) -> npt.NDArray[np.float64]:
    """The policy's output for the given camera frames (all by default): N x 6, the twist in physical units, or
    N x 7 for a policy with a gripper output (`Policy.outputs`), its command in [0, 1] last."""
    index = np.arange(len(session.images)) if frames is None else frames
    downs = _downs(session) if getattr(policy, "needs_down", False) else None
    out = np.zeros((len(index), int(getattr(policy, "outputs", 6))))
    for a in range(0, len(index), batch):
        part = index[a : a + batch]
        images = decode_rgb([session.images[i] for i in part])
        got = policy.batch(images) if downs is None else policy.batch(images, downs[part])
        out[a : a + len(part)] = got[:, : out.shape[1]]
    return out


def run_policy(
    policy: Any, session: SessionData, frames: npt.NDArray[np.int64] | None = None, batch: int = 64
) -> npt.NDArray[np.float64]:
    """The policy's twist (N x 6, physical units) for the given camera frames (all by default); a policy's gripper
    command (its 7th output, where it has one) is not part of it (`policy_outputs` has it)."""
    return policy_outputs(policy, session, frames, batch)[:, :6]


def _downs(session: SessionData) -> npt.NDArray[np.float64]:
    """Which way was down in the flange frame at each camera frame: from the latest flange pose at or before
    it (the first pose for frames before any), for a policy that takes it."""
    from demotape.robot import down_in_flange

    if session.ee_pose is None or len(session.ee_pose.stamps) == 0:
        raise PlayerError(
            "the policy takes which way is down in the camera's frame (down_input), and this session has no "
            "flange poses to give it"
        )
    latest = np.searchsorted(session.ee_pose.stamps, session.image_stamps, side="right") - 1
    return down_in_flange(session.ee_pose.values[np.clip(latest, 0, None), 3:7])
