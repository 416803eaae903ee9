"""One pass over a slice input (an MCAP file or a rosbag2 directory): the messages of every usable topic,
undecoded, images spilled to disk as they come (`_spill`), so what a pass holds in memory does not grow with
the images.

Which messages a pass keeps: those of the types the slicer can use on any topic (images, twists, poses, the
record button), and on demotape's sensor topics (docs/format.md, "Sensors beyond the wrist camera") those of the
type the registry gives them; everything else is passed over. Decoding and choosing topics is `_inputs`'s.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from demotape.recorder import SESSION_METADATA, RecorderError, TopicRead
from demotape.recorder import topics as session_topics
from demotape.recorder.edits import EditLog, load_edits
from demotape.recorder.read import MAX_STAMP_NS, RawMessage, decode_messages
from demotape.recorder.reader import McapStream

from ._spill import Spill
from .errors import DatasetError

COMPRESSED_IMAGE = session_topics.IMAGE.msgtype
RAW_IMAGE = "sensor_msgs/msg/Image"
IMAGE_TYPES = (COMPRESSED_IMAGE, RAW_IMAGE)
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
USABLE = {
    *IMAGE_TYPES,
    *session_topics.TELEOP_TWIST.types,
    session_topics.POSE_STAMPED,
    session_topics.RECORDING.msgtype,
}
# demotape's sensor topics, kept by name (a JointState or a Float64 elsewhere is not a sensor's).
SENSOR_TOPICS = {
    s.name: s for s in (session_topics.WRENCH, session_topics.GRIPPER_COMMAND, session_topics.GRIPPER_STATE)
}


def sensor_types(topic: str) -> tuple[str, ...]:
    """The types a sensor topic is kept as (its registry entry's, a named camera's image type); () otherwise."""
    spec = SENSOR_TOPICS.get(topic)
    if spec is not None:
        return spec.types
    camera = session_topics.camera_of(topic)
    if camera is None:
        return ()
    return (COMPRESSED_IMAGE,) if topic == session_topics.camera_image(camera).name else (CAMERA_INFO,)


class Spilled(NamedTuple):
    """An image message on the spill: its type, log time [ns] and where its CDR lies (offset, length [bytes])."""

    schema: str
    log_time: int
    offset: int
    length: int


@dataclass
class Raw:
    """An input's messages of the usable types, undecoded, before its topics are chosen.

    Attributes:
        kind: "demotape", "ros2-mcap" or "rosbag2".
        msgtypes: per topic, its ROS 2 type.
        messages: per topic, its non-image messages in file order (log times past int64 left out, counted in
            `late`).
        spilled: per topic, its image messages in file order, their CDR on `spill`.
        spill: the file the images are on.
        metadata: the MCAP metadata records (name -> string map).
        broken: why the file ended early, None for a whole file.
        last: per topic, its newest log time [ns].
        scenes: a session's `/scene`, decoded in the pass (None for bags).
        edit_log: loads the session's demo edits (None where it has no session id).
    """

    kind: str
    msgtypes: dict[str, str | None]
    messages: dict[str, list[RawMessage]]
    spilled: dict[str, list[Spilled]]
    spill: Spill
    metadata: dict[str, dict[str, str]]
    broken: str | None = None
    late: int = 0
    last: dict[str, int] = field(default_factory=dict)
    scenes: TopicRead | None = None
    edit_log: Callable[[], EditLog | None] = lambda: None


class _Pass:
    """What one pass keeps, message by message."""

    def __init__(self, spill: Spill) -> None:
        self.spill = spill
        self.msgtypes: dict[str, str | None] = {}
        self.messages: dict[str, list[RawMessage]] = defaultdict(list)
        self.spilled: dict[str, list[Spilled]] = defaultdict(list)
        self.scenes: list[RawMessage] = []
        self.last: dict[str, int] = {}
        self.late = 0

    def add(self, topic: str, schema: str | None, encoding: str, log_time: int, data: bytes) -> None:
        scene = topic == session_topics.SCENE.name and encoding == "cdr" and schema in session_topics.SCENE.types
        usable = encoding == "cdr" and schema is not None and (schema in USABLE or schema in sensor_types(topic))
        if not (scene or usable):
            return
        self.msgtypes[topic] = schema
        if log_time > MAX_STAMP_NS:  # no int64 stamp holds it
            self.late += 1
            return
        self.last[topic] = max(self.last.get(topic, log_time), log_time)
        if scene:
            self.scenes.append(RawMessage(schema, encoding, log_time, data))
        elif schema in IMAGE_TYPES:
            assert schema is not None
            self.spilled[topic].append(Spilled(schema, log_time, *self.spill.append(data)))
        else:
            self.messages[topic].append(RawMessage(schema, encoding, log_time, data))


def _collect_mcap(path: Path, spill: Spill) -> Raw:
    # MCAP allows log times past int64 (uint64); no int64 stamp holds them, so they are skipped (and counted).
    stream = McapStream(path)
    got = _Pass(spill)
    for m in stream:
        got.add(m.topic, m.schema, m.encoding, m.log_time, m.data)
    session = stream.metadata.get(SESSION_METADATA)
    kind = "demotape" if session is not None else "ros2-mcap"
    broken = None if stream.state.complete else stream.state.reason
    session_id = (session or {}).get("session_id", "")
    scenes = decode_messages(got.scenes, session_topics.SCENE)
    return Raw(
        kind,
        got.msgtypes,
        dict(got.messages),
        dict(got.spilled),
        spill,
        stream.metadata,
        broken,
        got.late,
        got.last,
        scenes,
        (lambda: load_edits(stream.path, session_id)) if session_id else (lambda: None),
    )


def _collect_bag(path: Path, spill: Spill) -> Raw:
    from rosbags.rosbag2 import Reader

    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.msgtype in USABLE or c.msgtype in sensor_types(c.topic)]
            got = _Pass(spill)
            for conn in conns:
                got.msgtypes[conn.topic] = conn.msgtype
            for conn, stamp, data in reader.messages(connections=conns):
                got.add(conn.topic, conn.msgtype, "cdr", int(stamp), bytes(data))
            return Raw(
                "rosbag2", got.msgtypes, dict(got.messages), dict(got.spilled), spill, {}, late=got.late, last=got.last
            )
    except Exception as err:  # rosbags raises many types for a bad bag
        raise DatasetError(f"cannot read ROS 2 bag {path}: {err}") from None


def collect(path: Path, spill: Spill) -> Raw:
    """One pass over an input: a rosbag2 directory, else an MCAP file; its images go to `spill`.

    Raises:
        DatasetError: no such input, or one that does not read.
    """
    if not path.exists():
        raise DatasetError(f"no such input: {path}")
    try:
        return _collect_bag(path, spill) if path.is_dir() else _collect_mcap(path, spill)
    except RecorderError as err:
        raise DatasetError(str(err)) from err
