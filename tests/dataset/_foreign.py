"""Sensor sessions rewritten by a writer that is not demotape's: the mcap library's own Writer, every message
decoded and encoded again with rosbags' typestore (not demotape.recorder.ros2), altered on the way.

`sensor_session` records one real session with every sensor (tests/_sensors.py) per test session; `rewrite`
copies it message by message through an `Alter` (which may drop, change or add messages) into a new file.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from mcap.reader import make_reader
from mcap.writer import Writer
from rosbags.typesys import Stores, get_typestore

TYPES = get_typestore(Stores.ROS2_HUMBLE)
SCENE_IMAGE = "/camera/scene/image/compressed"
SCENE_INFO = "/camera/scene/camera_info"
WRIST_IMAGE = "/camera/image/compressed"
WRENCH = "/wrench"


class Message(NamedTuple):
    """One message of the copy: topic, ROS 2 type, log time [ns] and the decoded message (rosbags' class)."""

    topic: str
    msgtype: str
    log_time: int
    msg: Any

    @property
    def stamp(self) -> int:
        """Its header stamp [ns] (the log time for a message without a header)."""
        header = getattr(self.msg, "header", None)
        return self.log_time if header is None else header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


# What becomes of each message (with the session's first stamp [ns]): the messages written in its place.
Alter = Callable[[Message, int], list[Message]]


def with_stamp(msg: Any, stamp: int) -> Any:
    """The message with its header stamp set to `stamp` [ns]."""
    msg.header.stamp = TYPES.types["builtin_interfaces/msg/Time"](
        sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000
    )
    return msg


def messages(path: Path) -> Iterator[tuple[Message, str, bytes]]:
    """A session's messages in file order, decoded by rosbags: (message, schema encoding, schema text)."""
    with open(path, "rb") as f:
        for schema, channel, raw in make_reader(f).iter_messages(log_time_order=False):
            assert schema is not None
            msg = TYPES.deserialize_cdr(raw.data, schema.name)
            yield Message(channel.topic, schema.name, raw.log_time, msg), schema.encoding, schema.data


def rewrite(
    src: Path, dst: Path, alter: Alter | None = None, meta: Callable[[dict[str, str]], dict[str, str]] | None = None
) -> Path:
    """Copies session `src` to `dst` with the mcap library's Writer, each message through `alter`, the
    `demotape.session` metadata through `meta`; returns `dst`."""
    with open(src, "rb") as f:
        records = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    first = min(m.log_time for m, _, _ in messages(src))
    with open(dst, "wb") as out:
        w = Writer(out)
        w.start(profile="ros2", library="foreign-test-writer")
        for name, record in records.items():
            if name == "demotape.session" and meta is not None:
                record = meta(record)
            w.add_metadata(name, record)
        channels: dict[str, int] = {}
        for m, encoding, text in messages(src):
            for out_msg in alter(m, first) if alter is not None else [m]:
                if out_msg.topic not in channels:
                    schema = w.register_schema(out_msg.msgtype, encoding, text)
                    channels[out_msg.topic] = w.register_channel(out_msg.topic, "cdr", schema)
                data = TYPES.serialize_cdr(out_msg.msg, out_msg.msgtype)
                w.add_message(channels[out_msg.topic], out_msg.log_time, bytes(data), out_msg.log_time)
        w.finish()
    return dst


def between(m: Message, first: int, a_s: float, b_s: float) -> bool:
    """Whether a message's stamp lies in [a_s, b_s) seconds after the session's first message."""
    return a_s * 1e9 <= m.stamp - first < b_s * 1e9


_RECORDED: dict[Path, Path] = {}


def sensor_session(base: Path) -> Path:
    """One real 20-s sensor session (the cup task's teacher, a demo from 14.5 s on) under `base`, recorded once
    per test run and shared by the modules that ask for it."""
    from tests._sensors import record_sensor_session

    if base not in _RECORDED:
        _RECORDED[base] = record_sensor_session(base / "sensor-session", seconds=20.0, seed=0)
    return _RECORDED[base]
