"""A demotape session read into arrays for viewing and replay (any ROS 2 MCAP with the session's topics)."""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from demotape.recorder import SESSION_METADATA, McapStream, RecorderError, topics
from demotape.recorder.demos import demo_at, demo_intervals
from demotape.recorder.edits import DemoEdits, apply_edits, load_edits
from demotape.recorder.ros2 import deserialize, stamp_ns

from .errors import PlayerError

_MAX_STAMP_NS = 2**63 - 1
TWIST_TOPICS = {
    "teleop": topics.TELEOP_TWIST.name,
    "safety": topics.SAFETY_TWIST.name,
    "applied": topics.ROBOT_TWIST.name,
    "policy": topics.POLICY_TWIST.name,
}


@dataclass
class Series:
    """Stamps [ns, session clock] and values (N x k) of one topic, sorted by stamp."""

    stamps: npt.NDArray[np.int64]
    values: npt.NDArray[np.float64]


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
        cup_quat: Series of the target's orientations (qx, qy, qz, qw) beside `cup`, or None.
    """

    path: Path
    image_stamps: npt.NDArray[np.int64]
    images: list[bytes]
    twists: dict[str, Series]
    ee_pose: Series | None
    cup: Series | None
    button: Series | None
    metadata: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, str] = field(default_factory=dict)
    joints: Series | None = None
    edits: DemoEdits = field(default_factory=DemoEdits)
    cup_quat: Series | None = None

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


def _series(rows: list[tuple[int, tuple[float, ...]]], width: int) -> Series:
    rows.sort(key=lambda r: r[0])
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    values = np.array([r[1] for r in rows], dtype=np.float64).reshape(-1, width)
    return Series(stamps, values)


def _decode_metadata(raw: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in raw.items():
        try:
            out[key] = json.loads(value) if value[:1] in "{[" else value
        except ValueError:
            out[key] = value
    return out


def load_session(path: str | Path, joints: bool = True) -> SessionData:
    """Reads a session MCAP (truncated files too: what is complete); `joints=False` skips the joint states.

    Raises:
        PlayerError: not readable, or no camera images.
    """
    path = Path(path)
    # Each topic is read only with the type the format gives it; a foreign type on a known name is skipped.
    specs = (topics.IMAGE, topics.EE_POSE, topics.RECORDING, topics.CUP_POSE, topics.JOINT_STATES)
    wanted = {spec.name: (spec.msgtype,) for spec in specs if joints or spec is not topics.JOINT_STATES}
    wanted |= {name: (topics.TELEOP_TWIST.msgtype, "geometry_msgs/msg/Twist") for name in TWIST_TOPICS.values()}
    images: list[tuple[int, bytes]] = []
    rows: dict[str, list[tuple[int, tuple[float, ...]]]] = defaultdict(list)
    foreign: dict[str, str] = {}
    try:
        stream = McapStream(path, topics=set(wanted))
        for m in stream:
            if m.encoding != "cdr" or m.schema not in wanted[m.topic]:
                foreign[m.topic] = f"{m.schema or 'no schema'} ({m.encoding})"
                continue
            msg = deserialize(m.data, m.schema)
            t = stamp_ns(msg, m.log_time)
            if t > _MAX_STAMP_NS:  # a uint64 log time past int64 (corrupt): no stamp array can hold it
                continue
            if m.topic == topics.IMAGE.name:
                images.append((t, msg.data.tobytes()))
            elif m.topic in (topics.EE_POSE.name, topics.CUP_POSE.name):
                p, q = msg.pose.position, msg.pose.orientation
                rows[m.topic].append((t, (p.x, p.y, p.z, q.x, q.y, q.z, q.w)))
            elif m.topic == topics.JOINT_STATES.name:
                position = _ur_order(msg)
                if position is not None:
                    rows[m.topic].append((t, position))
            elif m.topic == topics.RECORDING.name:
                rows[m.topic].append((t, (float(msg.data),)))
            else:
                b = getattr(msg, "twist", msg)
                rows[m.topic].append((t, (b.linear.x, b.linear.y, b.linear.z, b.angular.x, b.angular.y, b.angular.z)))
    except RecorderError as err:
        raise PlayerError(str(err)) from err
    if not images:
        kind = foreign.get(topics.IMAGE.name)
        found = f" (it carries {kind}, not {topics.IMAGE.msgtype})" if kind else ""
        raise PlayerError(f"{path} has no images on {topics.IMAGE.name}{found}")
    images.sort(key=lambda r: r[0])
    metadata = _decode_metadata(stream.metadata.get(SESSION_METADATA, {}))
    edits = DemoEdits()
    if metadata.get("session_id"):
        try:
            edits = load_edits(path, str(metadata["session_id"])).state()
        except RecorderError as err:
            raise PlayerError(str(err)) from err
    twists = {name: _series(rows[topic], 6) for name, topic in TWIST_TOPICS.items() if rows.get(topic)}
    cup = _series(rows[topics.CUP_POSE.name], 7) if rows.get(topics.CUP_POSE.name) else None
    return SessionData(
        path=path,
        image_stamps=np.array([t for t, _ in images], dtype=np.int64),
        images=[b for _, b in images],
        twists=twists,
        ee_pose=_series(rows[topics.EE_POSE.name], 7) if rows.get(topics.EE_POSE.name) else None,
        cup=Series(cup.stamps, cup.values[:, :3]) if cup is not None else None,
        button=_series(rows[topics.RECORDING.name], 1) if rows.get(topics.RECORDING.name) else None,
        metadata=metadata,
        summary=stream.metadata.get("demotape.summary", {}),
        joints=_series(rows[topics.JOINT_STATES.name], 6) if rows.get(topics.JOINT_STATES.name) else None,
        edits=edits,
        cup_quat=Series(cup.stamps, cup.values[:, 3:]) if cup is not None else None,
    )


def _ur_order(msg: Any) -> tuple[float, ...] | None:
    """The six UR joint positions of a JointState in UR order (by name when named), or None if not six."""
    from demotape.robot.arm import JOINT_NAMES

    position = [float(p) for p in msg.position]
    names = list(msg.name)
    if names and set(JOINT_NAMES) <= set(names):
        return tuple(position[names.index(n)] for n in JOINT_NAMES)
    return tuple(position) if len(position) == len(JOINT_NAMES) else None


def decode_rgb(jpegs: list[bytes]) -> list[npt.NDArray[np.uint8]]:
    """JPEG bytes -> HxWx3 uint8 RGB images (what a Policy takes)."""
    import cv2

    out = []
    for jpeg in jpegs:
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise PlayerError("a camera frame is not a decodable JPEG")
        out.append(np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), dtype=np.uint8))
    return out


def run_policy(
    policy: Any, session: SessionData, frames: npt.NDArray[np.int64] | None = None, batch: int = 64
) -> npt.NDArray[np.float64]:
    """The policy's twist (N x 6, physical units) for the given camera frames (all by default)."""
    index = np.arange(len(session.images)) if frames is None else frames
    downs = _downs(session) if getattr(policy, "needs_down", False) else None
    out = np.zeros((len(index), 6))
    for a in range(0, len(index), batch):
        part = index[a : a + batch]
        images = decode_rgb([session.images[i] for i in part])
        out[a : a + len(part)] = policy.batch(images) if downs is None else policy.batch(images, downs[part])
    return out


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
