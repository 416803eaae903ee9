"""Reading slice inputs: demotape sessions, bare ROS 2 MCAP files and rosbag2 directories.

One pass per input collects the payloads of every topic of a usable type (`recorder.read_session` for MCAP files,
rosbags for bag directories); topics are then chosen (by flag, by demotape's names, or by type when there is
exactly one candidate) and only those are decoded, through the recorder's topic registry
(`recorder.read.decode_messages`).
"""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from demotape.recorder import SESSION_METADATA, RecorderError, TopicRead, read_session
from demotape.recorder import topics as session_topics
from demotape.recorder.demos import demo_intervals
from demotape.recorder.edits import EditLog, unknown_demos
from demotape.recorder.read import MAX_STAMP_NS, RawMessage, decode_messages
from demotape.robot.task.spec import Task

from ._sensor_input import SensorInput
from .errors import DatasetError
from .task import legacy_task, session_task

COMPRESSED_IMAGE = session_topics.IMAGE.msgtype
RAW_IMAGE = "sensor_msgs/msg/Image"
TWIST_STAMPED = session_topics.TWIST_STAMPED
TWIST = session_topics.BARE_TWIST
POSE_STAMPED = session_topics.POSE_STAMPED
BOOL = session_topics.RECORDING.msgtype
IMAGE_TYPES = (COMPRESSED_IMAGE, RAW_IMAGE)
TWIST_TYPES = session_topics.TELEOP_TWIST.types
_USABLE = {*IMAGE_TYPES, *TWIST_TYPES, POSE_STAMPED, BOOL}
_RAW_ENCODINGS = {"rgb8": cv2.COLOR_RGB2BGR, "bgr8": None, "mono8": None}
RAW_JPEG_QUALITY = 95


@dataclass
class InputData:
    """One input, decoded: sorted stamps [ns] and payloads of the chosen topics.

    Attributes:
        kind: "demotape" (a session file), "ros2-mcap" (a bare ROS 2 MCAP), "rosbag2" (a bag directory) or
            "lerobot" (a LeRobot v3.0 dataset directory).
        session_kind: a demotape session's kind: "teleop" (demonstrations) or "deploy" (whose record-button-on
            segments are an operator's corrections during takeover).
        image_topic, twist_topic, pose_topic, button_topic: the topics used (pose and button may be None).
        images: JPEG bytes per image, in stamp order; bad ones are None (counted in `dropped`).
        twists: (N, 6) float64, in twist stamp order.
        poses: (N, 7) float64 (x, y, z, qx, qy, qz, qw), or empty.
        dropped: frames dropped while reading, by reason.
        warnings: one line each, for the user.
        corrections: per image, whether it is an operator's correction (a LeRobot `intervention` flag); None
            when the input says nothing per frame.
        edits: a demotape session's demo edits (its sidecar), None when it has none.
        task: the task the input is of: a session's `task_spec`; the cup task for sessions without one and
            for inputs without demotape metadata.
        scene_stamps, scenes: a varied session's `/scene` messages (the scene in force from each stamp on,
            `robot.Scene.to_dict()`); empty for every other input.
        sensors: its sensors beyond the wrist camera (other cameras, wrench, gripper), None where it has none.
    """

    path: Path
    kind: str
    session_id: str
    sha256: str
    image_topic: str
    twist_topic: str
    pose_topic: str | None
    button_topic: str | None
    image_stamps: npt.NDArray[np.int64]
    images: list[bytes | None]
    twist_stamps: npt.NDArray[np.int64]
    twists: npt.NDArray[np.float64]
    pose_stamps: npt.NDArray[np.int64]
    poses: npt.NDArray[np.float64]
    button_stamps: npt.NDArray[np.int64] | None
    button_on: npt.NDArray[np.bool_] | None
    end_ns: int
    dropped: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    session_kind: str = ""  # a demotape session's kind ("teleop", "deploy"); "" for other inputs
    corrections: npt.NDArray[np.bool_] | None = None
    edits: EditLog | None = None
    task: Task = field(default_factory=legacy_task)
    scene_stamps: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    scenes: list[dict[str, Any]] = field(default_factory=list)
    sensors: SensorInput | None = None

    def scene_at(self, stamp: int) -> dict[str, Any] | None:
        """The scene in force at `stamp` (the latest `/scene` at or before it), or None."""
        k = int(np.searchsorted(self.scene_stamps, stamp, side="right")) - 1
        return self.scenes[k] if k >= 0 else None

    def is_correction(self, index: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """Whether each of these images is a correction: every demo frame of a deploy session, else as flagged."""
        if self.session_kind == "deploy":
            return np.ones(len(index), dtype=bool)
        return self.corrections[index] if self.corrections is not None else np.zeros(len(index), dtype=bool)

    @property
    def start_ns(self) -> int:
        """Stamp of the first image [ns]."""
        return int(self.image_stamps[0])


@dataclass
class _Raw:
    """An input's messages of the usable types, undecoded, before its topics are chosen.

    Attributes:
        msgtypes: per topic, its ROS 2 type.
        messages: per topic, its messages in file order (log times past int64 left out, counted in `late`).
        last: per topic, its newest log time [ns].
        scenes: a session's `/scene`, decoded in the pass (None for bags).
        edit_log: loads the session's demo edits (None where it has no session id).
    """

    kind: str
    msgtypes: dict[str, str | None]
    messages: dict[str, list[RawMessage]]
    metadata: dict[str, dict[str, str]]
    broken: str | None = None
    late: int = 0
    last: dict[str, int] = field(default_factory=dict)
    scenes: TopicRead | None = None
    edit_log: Callable[[], EditLog | None] = lambda: None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    for f in files:
        with open(f, "rb") as fh:
            while block := fh.read(1 << 20):
                h.update(block)
    return h.hexdigest()


def _collect_mcap(path: Path) -> _Raw:
    # MCAP allows log times past int64 (uint64); no int64 stamp holds them, so they are skipped (and counted).
    rec = read_session(path, (session_topics.SCENE,), by_type=_USABLE, skip_late=True)
    kind = "demotape" if rec.is_session else "ros2-mcap"
    broken = None if rec.state.complete else rec.state.reason
    scenes = rec.topics[session_topics.SCENE.name]
    return _Raw(kind, rec.types, rec.raw, rec.records, broken, rec.late, rec.last_log_time, scenes, rec.edit_log)


def _collect_bag(path: Path) -> _Raw:
    from rosbags.rosbag2 import Reader

    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.msgtype in _USABLE]
            messages: dict[str, list[RawMessage]] = defaultdict(list)
            late = 0
            for conn, stamp, data in reader.messages(connections=conns):
                if int(stamp) > MAX_STAMP_NS:
                    late += 1
                    continue
                messages[conn.topic].append(RawMessage(conn.msgtype, "cdr", int(stamp), bytes(data)))
            last = {topic: max(m.log_time for m in items) for topic, items in messages.items()}
            return _Raw("rosbag2", {c.topic: c.msgtype for c in conns}, messages, {}, late=late, last=last)
    except Exception as err:  # rosbags raises many types for a bad bag
        raise DatasetError(f"cannot read ROS 2 bag {path}: {err}") from None


def _choose(raw: _Raw, types: tuple[str, ...], flag: str | None, preferred: str | None, what: str) -> str:
    if flag is not None:
        if flag not in raw.msgtypes:
            listed = ", ".join(f"{t} ({m})" for t, m in sorted(raw.msgtypes.items())) or "none"
            raise DatasetError(f"no {what} topic {flag!r}; usable topics: {listed}")
        if raw.msgtypes[flag] not in types:
            raise DatasetError(f"topic {flag!r} is {raw.msgtypes[flag]}, not one of {', '.join(types)}")
        return flag
    if preferred is not None and raw.msgtypes.get(preferred) in types:
        return preferred
    candidates = sorted(t for t, m in raw.msgtypes.items() if m in types)
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        raise DatasetError(
            f"no {what} topic (types {', '.join(types)}); topics: {', '.join(sorted(raw.msgtypes)) or 'none'}"
        )
    raise DatasetError(f"several {what} topics, choose one with --{what}-topic: {', '.join(candidates)}")


def _jpeg_of(msg: Any) -> bytes | None:
    """JPEG bytes of an image message (CompressedImage or Image), copied untouched when already JPEG; None if
    unusable."""
    if getattr(type(msg), "__msgtype__", COMPRESSED_IMAGE) == COMPRESSED_IMAGE:
        data = msg.data.tobytes()
        if "jpeg" in msg.format.lower() or "jpg" in msg.format.lower():
            # A whole JPEG starts with SOI and ends with EOI; a truncated one lacks the end.
            return data if data[:2] == b"\xff\xd8" and data.rstrip(b"\x00")[-2:] == b"\xff\xd9" else None
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    else:
        if msg.encoding not in _RAW_ENCODINGS:
            raise DatasetError(
                f"raw image encoding {msg.encoding!r} unsupported; supported: {', '.join(_RAW_ENCODINGS)}"
            )
        channels = 1 if msg.encoding == "mono8" else 3
        if not (
            msg.width and msg.height and msg.step >= msg.width * channels and len(msg.data) == msg.height * msg.step
        ):
            return None  # the pixels do not fill the size the header claims
        rows = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.step)
        image = rows[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
        code = _RAW_ENCODINGS[msg.encoding]
        image = cv2.cvtColor(image, code) if code is not None else image
    if image is None:
        return None
    ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, RAW_JPEG_QUALITY])
    return jpeg.tobytes() if ok else None


# The topics the slicer picks, decoded by the registry's entries (renamed for the topic picked); an image topic
# may also hold raw images, and every image becomes whole JPEG bytes (or None).
_IMAGE = session_topics.IMAGE._replace(accepts=(RAW_IMAGE,), decode=_jpeg_of)
_TWIST = session_topics.TELEOP_TWIST
_POSE = session_topics.EE_POSE
_BUTTON = session_topics.RECORDING


def _warn_backwards(file_stamps: npt.NDArray[np.int64], what: str, warnings: list[str]) -> None:
    """Warns once when stamps were not monotonic in file order (they are sorted by stamp)."""
    back = int(np.sum(np.diff(file_stamps) < 0))
    if back:
        warnings.append(f"{back} {what} timestamps go backwards; sorted by stamp")


def _warn_corrupt(read: TopicRead, msgtype: str | None, warnings: list[str]) -> None:
    if read.corrupt:
        warnings.append(f"{read.corrupt} {read.spec.name} messages are not valid {msgtype}; skipped")


def _decode_images(
    raw: _Raw, topic: str, warnings: list[str], dropped: dict[str, int]
) -> tuple[Any, list[bytes | None]]:
    # A corrupt message is a bad frame, as a corrupt JPEG is: kept (at its log time) to be counted as dropped.
    read = decode_messages(raw.messages.get(topic, ()), _IMAGE._replace(name=topic), bad="keep")
    _warn_backwards(read.file_stamps, "image", warnings)
    imgs: list[bytes | None] = read.payloads
    bad = sum(1 for im in imgs if im is None)
    if bad:
        warnings.append(f"{bad} images are not whole JPEG (or decodable) images; dropped")
        dropped["bad_image"] = bad
    return read.stamps, imgs


def _decode_twists(raw: _Raw, topic: str, warnings: list[str], dropped: dict[str, int]) -> tuple[Any, Any]:
    read = decode_messages(raw.messages.get(topic, ()), _TWIST._replace(name=topic))
    _warn_corrupt(read, raw.msgtypes[topic], warnings)
    _warn_backwards(read.file_stamps, "twist", warnings)
    finite = np.all(np.isfinite(read.values), axis=1)
    if not finite.all():
        n = int((~finite).sum())
        warnings.append(f"{n} twists are NaN or infinite; the images they pair with are dropped")
    return read.stamps, read.values


def _decode_poses(raw: _Raw, topic: str | None, warnings: list[str]) -> tuple[Any, Any]:
    if topic is None:
        return np.zeros(0, np.int64), np.zeros((0, 7))
    read = decode_messages(raw.messages.get(topic, ()), _POSE._replace(name=topic))
    _warn_corrupt(read, POSE_STAMPED, warnings)
    _warn_backwards(read.file_stamps, "pose", warnings)
    return read.stamps, read.values


def _decode_button(raw: _Raw, topic: str, warnings: list[str]) -> tuple[Any, Any]:
    """The record button's (stamps, states), by stamp and, at one stamp, off before on."""
    read = decode_messages(raw.messages.get(topic, ()), _BUTTON._replace(name=topic))
    _warn_corrupt(read, BOOL, warnings)
    on = read.values[:, 0] > 0.5
    order = np.lexsort((on, read.stamps))
    return read.stamps[order], on[order]


def _decode_scenes(raw: _Raw, warnings: list[str]) -> tuple[npt.NDArray[np.int64], list[dict[str, Any]]]:
    """A session's `/scene` messages in stamp order: (stamps, scenes); one that is not a JSON object is skipped."""
    topic = session_topics.SCENE.name
    read = raw.scenes
    if topic not in raw.msgtypes or read is None:
        return np.zeros(0, dtype=np.int64), []
    _warn_corrupt(read, session_topics.SCENE.msgtype, warnings)
    stamps, scenes = [], []
    for t, text in zip(read.stamps.tolist(), read.payloads, strict=True):
        try:
            scene = json.loads(text)
        except ValueError:
            scene = None
        if isinstance(scene, dict):
            stamps.append(t)
            scenes.append(scene)
    if len(scenes) < len(read):
        warnings.append(f"{len(read) - len(scenes)} {topic} messages are not JSON objects; skipped")
    return np.array(stamps, dtype=np.int64), scenes


def _edits(raw: _Raw, button_on: Any, warnings: list[str]) -> EditLog | None:
    """A demotape session's edits (None without any); warns about demos they name that the file lacks."""
    try:
        log = raw.edit_log()
    except RecorderError as err:
        raise DatasetError(str(err)) from err
    if log is None or not log.edits:
        return None
    demos = 0 if button_on is None else len(demo_intervals(np.zeros(len(button_on), np.int64), button_on, 0)[0])
    missing = unknown_demos(log.state(), demos)
    if missing:
        warnings.append(f"{log.path} names demos {missing} the file does not have ({demos} demos); ignored")
    return log


class _Topics(NamedTuple):
    """The topics an input is read from (pose and button may be None)."""

    image: str
    twist: str
    pose: str | None
    button: str | None


def _collect(path: Path) -> _Raw:
    """One pass over an input: a rosbag2 directory, else an MCAP file."""
    if not path.exists():
        raise DatasetError(f"no such input: {path}")
    try:
        return _collect_bag(path) if path.is_dir() else _collect_mcap(path)
    except RecorderError as err:
        raise DatasetError(str(err)) from err


def _file_warnings(raw: _Raw) -> list[str]:
    """What is wrong with the file as a whole: a broken end, log times past int64."""
    warnings: list[str] = []
    if raw.broken is not None:
        warnings.append(f"truncated or incomplete file ({raw.broken}); using what is complete")
    if raw.late:
        warnings.append(f"{raw.late} messages have log times beyond 2^63 - 1 ns (corrupt?); skipped")
    return warnings


def _choose_topics(raw: _Raw, image_topic: str | None, twist_topic: str | None) -> _Topics:
    """The image and twist topics (by flag, by demotape's names, or the one of their type), the pose topic
    (demotape's, else the only PoseStamped one) and a session's record button."""
    demotape = raw.kind == "demotape"
    image = _choose(raw, IMAGE_TYPES, image_topic, session_topics.IMAGE.name if demotape else None, "image")
    twist = _choose(raw, TWIST_TYPES, twist_topic, session_topics.TELEOP_TWIST.name if demotape else None, "twist")
    pose_candidates = sorted(t for t, m in raw.msgtypes.items() if m == POSE_STAMPED)
    pose = (
        session_topics.EE_POSE.name
        if demotape and session_topics.EE_POSE.name in raw.msgtypes
        else (pose_candidates[0] if len(pose_candidates) == 1 else None)
    )
    button = session_topics.RECORDING.name if demotape and session_topics.RECORDING.name in raw.msgtypes else None
    return _Topics(image, twist, pose, button)


def read_input(path: Path, image_topic: str | None = None, twist_topic: str | None = None) -> InputData:
    """Reads and decodes one slice input.

    Raises:
        DatasetError: not readable, a topic missing or ambiguous, or no images at all.
    """
    raw = _collect(path)
    demotape = raw.kind == "demotape"
    # Before anything is decoded: a session whose stored task does not read is refused at once.
    task = session_task(raw.metadata.get(SESSION_METADATA, {}), str(path)) if demotape else legacy_task()
    warnings = _file_warnings(raw)
    dropped: dict[str, int] = {}
    chosen = _choose_topics(raw, image_topic, twist_topic)
    image_stamps, images = _decode_images(raw, chosen.image, warnings, dropped)
    if len(image_stamps) == 0:
        raise DatasetError(f"{path}: no images on {chosen.image}")
    twist_stamps, twists = _decode_twists(raw, chosen.twist, warnings, dropped)
    pose_stamps, poses = _decode_poses(raw, chosen.pose, warnings)
    button = chosen.button
    button_stamps, button_on = _decode_button(raw, button, warnings) if button is not None else (None, None)
    scene_stamps, scenes = _decode_scenes(raw, warnings) if demotape else (np.zeros(0, dtype=np.int64), [])
    session = raw.metadata.get(SESSION_METADATA, {})
    edits = _edits(raw, button_on, warnings)
    return InputData(
        path=path,
        kind=raw.kind,
        session_id=session.get("session_id") or hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:32],
        sha256=_sha256(path),
        image_topic=chosen.image,
        twist_topic=chosen.twist,
        pose_topic=chosen.pose,
        button_topic=chosen.button,
        image_stamps=image_stamps,
        images=images,
        twist_stamps=twist_stamps,
        twists=twists,
        pose_stamps=pose_stamps,
        poses=poses,
        button_stamps=button_stamps,
        button_on=button_on,
        end_ns=max(int(image_stamps[-1]), *raw.last.values()),
        dropped=dropped,
        warnings=warnings,
        session_kind=session.get("kind", ""),
        edits=edits,
        task=task,
        scene_stamps=scene_stamps,
        scenes=scenes,
    )
