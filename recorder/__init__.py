"""The recorder room: sessions to MCAP (ROS 2 profile), inspection and crash recovery."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .config import RecordConfig
    from .errors import RecorderError
    from .loop import LoopConfig, LoopRun, LoopStats, run_loop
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
    from .session_run import SessionOutcome, SessionRun, run_session
    from .tick import DroppedTicks, Tick, TickObserver, TickSink, TickWriter
    from .topics import DEFAULT_JPEG_QUALITY, SESSION_METADATA, SUMMARY_METADATA, TopicSpec
    from .writer import SessionWriter

__all__ = [
    "DEFAULT_JPEG_QUALITY",
    "DroppedTicks",
    "FORMAT_VERSION",
    "LoopConfig",
    "LoopRun",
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
    "SessionRun",
    "SessionWriter",
    "Tick",
    "TickObserver",
    "TickSink",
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
