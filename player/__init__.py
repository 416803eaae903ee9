"""The player room: Rerun views of sessions and policies, offline policy replay (closed-loop deploy: #6)."""

from __future__ import annotations

from ._executor import ExecutorConfig
from .deploy import DeployConfig, TrialResult, deploy
from .errors import PlayerError
from .experiment import PRESETS, ExperimentConfig, experiment
from .poses import DEFAULT_POSES, HOLDOUT_POSES, load_poses
from .quickstart import QuickstartConfig, quickstart
from .replay import ReplayConfig, ReplayResult, metrics, replay
from .session import SessionData, load_session
from .view import blueprint, log_session, log_static, log_tick, session_blueprint, view

__all__ = [
    "DEFAULT_POSES",
    "DeployConfig",
    "ExecutorConfig",
    "ExperimentConfig",
    "HOLDOUT_POSES",
    "PRESETS",
    "PlayerError",
    "QuickstartConfig",
    "ReplayConfig",
    "ReplayResult",
    "SessionData",
    "TrialResult",
    "blueprint",
    "deploy",
    "experiment",
    "load_poses",
    "load_session",
    "log_session",
    "log_static",
    "log_tick",
    "metrics",
    "quickstart",
    "replay",
    "session_blueprint",
    "view",
]
