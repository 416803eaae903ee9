"""The gym wing: demotape's tasks as Gymnasium environments (`demotape.gym`, the `gym` extra; docs/gym.md).
An episode is a deploy trial stepped a tick at a time, through deploy's own start, loop, safety clip, goal
test and session writer; `GymConfig` imports without gymnasium, the rest needs it."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from ._require import GYM_MISSING, gymnasium
    from .config import GymConfig
    from .env import DemotapeEnv
    from .errors import GymMissingError, InvalidActionError
    from .registry import env_id, make, register_envs
    from .spaces import PIXELS, STATE

__all__ = [
    "DemotapeEnv",
    "GYM_MISSING",
    "GymConfig",
    "GymMissingError",
    "InvalidActionError",
    "PIXELS",
    "STATE",
    "env_id",
    "gymnasium",
    "make",
    "register_envs",
]

__getattr__, __dir__ = exports(__name__, __file__)
