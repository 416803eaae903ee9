"""The recorder room: sessions to MCAP (ROS 2 profile), inspection and crash recovery."""

from __future__ import annotations

from .errors import RecorderError
from .reader import McapMessage, McapStream
from .session import (
    FORMAT_VERSION,
    SESSION_METADATA,
    SUMMARY_METADATA,
    RecordConfig,
    RecordResult,
    Tick,
    TickWriter,
    record_session,
    session_filename,
    sim_session_metadata,
)
from .topics import TopicSpec
from .writer import SessionWriter

__all__ = [
    "FORMAT_VERSION",
    "McapMessage",
    "McapStream",
    "RecordConfig",
    "RecordResult",
    "RecorderError",
    "SESSION_METADATA",
    "SUMMARY_METADATA",
    "SessionWriter",
    "Tick",
    "TickWriter",
    "TopicSpec",
    "record_session",
    "session_filename",
    "sim_session_metadata",
]
