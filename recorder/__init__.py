"""The recorder room: sessions to MCAP (ROS 2 profile), inspection and crash recovery."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .config import RecordConfig
    from .errors import RecorderError
    from .loop import LoopConfig, LoopStats, SessionOutcome, run_loop, run_session
    from .plan import (
        FORMAT_VERSION,
        SessionPlan,
        robot_session_metadata,
        scene_json,
        session_filename,
        sim_session_metadata,
        sim_target,
        task_metadata,
        task_workspace,
    )
    from .read import SessionRead, TopicRead, read_session
    from .reader import McapMessage, McapStream
    from .session import RecordResult, record_session
    from .tick import Tick, TickObserver, TickWriter
    from .topics import DEFAULT_JPEG_QUALITY, SESSION_METADATA, SUMMARY_METADATA, TopicSpec
    from .writer import SessionWriter

__all__ = [
    "DEFAULT_JPEG_QUALITY",
    "FORMAT_VERSION",
    "LoopConfig",
    "LoopStats",
    "McapMessage",
    "McapStream",
    "RecordConfig",
    "RecordResult",
    "RecorderError",
    "SESSION_METADATA",
    "SUMMARY_METADATA",
    "SessionOutcome",
    "SessionPlan",
    "SessionRead",
    "SessionWriter",
    "Tick",
    "TickObserver",
    "TickWriter",
    "TopicRead",
    "TopicSpec",
    "read_session",
    "record_session",
    "robot_session_metadata",
    "run_loop",
    "run_session",
    "scene_json",
    "session_filename",
    "sim_session_metadata",
    "sim_target",
    "task_metadata",
    "task_workspace",
]

__getattr__, __dir__ = exports(__name__, __file__)
