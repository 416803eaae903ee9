"""The recorder room: sessions to MCAP (ROS 2 profile), inspection and crash recovery."""

from __future__ import annotations

from .errors import RecorderError
from .session import FORMAT_VERSION, RecordConfig, RecordResult, record_session
from .topics import TopicSpec
from .writer import SessionWriter

__all__ = [
    "FORMAT_VERSION",
    "RecordConfig",
    "RecordResult",
    "RecorderError",
    "SessionWriter",
    "TopicSpec",
    "record_session",
]
