"""Reading slice inputs: demotape sessions, bare ROS 2 MCAP files and rosbag2 directories.

One pass per input collects the payloads of every topic of a usable type (`_collect`: MCAP files through
`recorder.reader.McapStream`, bag directories through rosbags; images onto the slice's spill file as they come);
topics are then chosen (by flag, by demotape's names, or by type when there is exactly one candidate) and only
those are decoded, through the recorder's topic registry (`recorder.read.decode_messages`). A session's sensors
beyond the wrist camera are read by their names (`_sensor_input`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from demotape.recorder import SESSION_METADATA, RecorderError, TopicRead
from demotape.recorder import topics as session_topics
from demotape.recorder.demos import demo_intervals
from demotape.recorder.edits import EditLog, unknown_demos
from demotape.recorder.read import decode_messages
from demotape.robot.task.spec import Task

from ._collect import IMAGE_TYPES, Raw, collect
from ._images import RAW_JPEG_QUALITY as RAW_JPEG_QUALITY  # where raw images are encoded (docs/dataset.md)
from ._images import decode_images
from ._sensor_input import SensorInput, read_sensors
from ._spill import JpegColumn, Spill
from .errors import DatasetError
from .task import legacy_task, session_task

TWIST_STAMPED = session_topics.TWIST_STAMPED
TWIST = session_topics.BARE_TWIST
POSE_STAMPED = session_topics.POSE_STAMPED
BOOL = session_topics.RECORDING.msgtype
TWIST_TYPES = session_topics.TELEOP_TWIST.types


@dataclass
class InputData:
    """One input, decoded: sorted stamps [ns] and payloads of the chosen topics.

    Attributes:
        kind: "demotape" (a session file), "ros2-mcap" (a bare ROS 2 MCAP), "rosbag2" (a bag directory) or
            "lerobot" (a LeRobot v3.0 dataset directory).
        session_kind: a demotape session's kind: "teleop" (demonstrations) or "deploy" (whose record-button-on
            segments are an operator's corrections during takeover).
        image_topic, twist_topic, pose_topic, button_topic: the topics used (pose and button may be None).
        images: JPEG bytes per image, in stamp order; bad ones are None (counted in `dropped`): a list, or a
            `JpegColumn` on the slice's spill file.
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
        sensors: a session's sensors beyond the wrist camera (its other cameras, wrench, gripper), None where it
            has none.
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
    images: Sequence[bytes | None]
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


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    for f in files:
        with open(f, "rb") as fh:
            while block := fh.read(1 << 20):
                h.update(block)
    return h.hexdigest()


def _choose(raw: Raw, types: tuple[str, ...], flag: str | None, preferred: str | None, what: str) -> str:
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


# The topics the slicer picks, decoded by the registry's entries (renamed for the topic picked).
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
    raw: Raw, topic: str, warnings: list[str], dropped: dict[str, int]
) -> tuple[npt.NDArray[np.int64], JpegColumn]:
    # A corrupt message is a bad frame, as a corrupt JPEG is: kept (at its log time) to be counted as dropped.
    read = decode_images(raw, topic)
    _warn_backwards(read.file_stamps, "image", warnings)
    bad = int(read.images.missing.sum())
    if bad:
        warnings.append(f"{bad} images are not whole JPEG (or decodable) images; dropped")
        dropped["bad_image"] = bad
    return read.stamps, read.images


def _decode_twists(raw: Raw, topic: str, warnings: list[str], dropped: dict[str, int]) -> tuple[Any, Any]:
    read = decode_messages(raw.messages.get(topic, ()), _TWIST._replace(name=topic))
    _warn_corrupt(read, raw.msgtypes[topic], warnings)
    _warn_backwards(read.file_stamps, "twist", warnings)
    finite = np.all(np.isfinite(read.values), axis=1)
    if not finite.all():
        n = int((~finite).sum())
        warnings.append(f"{n} twists are NaN or infinite; the images they pair with are dropped")
    return read.stamps, read.values


def _decode_poses(raw: Raw, topic: str | None, warnings: list[str]) -> tuple[Any, Any]:
    if topic is None:
        return np.zeros(0, np.int64), np.zeros((0, 7))
    read = decode_messages(raw.messages.get(topic, ()), _POSE._replace(name=topic))
    _warn_corrupt(read, POSE_STAMPED, warnings)
    _warn_backwards(read.file_stamps, "pose", warnings)
    return read.stamps, read.values


def _decode_button(raw: Raw, topic: str, warnings: list[str]) -> tuple[Any, Any]:
    """The record button's (stamps, states), by stamp and, at one stamp, off before on."""
    read = decode_messages(raw.messages.get(topic, ()), _BUTTON._replace(name=topic))
    _warn_corrupt(read, BOOL, warnings)
    on = read.values[:, 0] > 0.5
    order = np.lexsort((on, read.stamps))
    return read.stamps[order], on[order]


def _decode_scenes(raw: Raw, warnings: list[str]) -> tuple[npt.NDArray[np.int64], list[dict[str, Any]]]:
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


def _edits(raw: Raw, button_on: Any, warnings: list[str]) -> EditLog | None:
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


def _file_warnings(raw: Raw) -> list[str]:
    """What is wrong with the file as a whole: a broken end, log times past int64."""
    warnings: list[str] = []
    if raw.broken is not None:
        warnings.append(f"truncated or incomplete file ({raw.broken}); using what is complete")
    if raw.late:
        warnings.append(f"{raw.late} messages have log times beyond 2^63 - 1 ns (corrupt?); skipped")
    return warnings


def _choose_topics(raw: Raw, image_topic: str | None, twist_topic: str | None) -> _Topics:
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


def read_input(
    path: Path, image_topic: str | None = None, twist_topic: str | None = None, spill: Spill | None = None
) -> InputData:
    """Reads and decodes one slice input.

    Args:
        path: a session file, a bare ROS 2 MCAP file or a rosbag2 directory.
        image_topic: the wrist camera's topic (None: demotape's, else the only image topic).
        twist_topic: the teacher twist's topic (None: demotape's, else the only twist topic).
        spill: the file its images go to (None: a spill of its own, deleted with the images).

    Raises:
        DatasetError: not readable, a topic missing or ambiguous, no images at all, or sensors that cannot be
            sliced (a wrench with NaN, a camera that never sends a frame).
    """
    raw = collect(path, spill if spill is not None else Spill(path))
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
    sensors = read_sensors(raw, path)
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
        sensors=sensors,
    )
