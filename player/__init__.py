"""The player room: playback. Rerun views of sessions (recorded and live) and offline replay of a policy
against the teacher. Deployment, studies and the quickstart are the lab's (`demotape.lab`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .config import ReplayConfig
    from .errors import PlayerError
    from .replay import ReplayResult, metrics, replay
    from .session import SessionData, load_session
    from .view import blueprint, log_session, log_static, log_tick, session_blueprint, view

__all__ = [
    "PlayerError",
    "ReplayConfig",
    "ReplayResult",
    "SessionData",
    "blueprint",
    "load_session",
    "log_session",
    "log_static",
    "log_tick",
    "metrics",
    "replay",
    "session_blueprint",
    "view",
]

__getattr__, __dir__ = exports(__name__, __file__)
