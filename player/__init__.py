"""The player room: Rerun views of sessions and policies, offline policy replay (closed-loop deploy: #6)."""

from __future__ import annotations

from .errors import PlayerError
from .replay import ReplayConfig, ReplayResult, metrics, replay
from .session import SessionData, load_session
from .view import blueprint, log_session, view

__all__ = [
    "PlayerError",
    "ReplayConfig",
    "ReplayResult",
    "SessionData",
    "blueprint",
    "load_session",
    "log_session",
    "metrics",
    "replay",
    "view",
]
