"""demotape's tasks as Gymnasium environments (the `gym` extra: pip install 'demotape[gym]'; docs/gym.md).

Importing this module registers `demotape/TASK-v0` for every built-in task, so after `import demotape.gym`,
`gymnasium.make("demotape/cup-v0", poses="holdout", condition="dim", camera_size=96)` makes one; so does
`gymnasium.make("demotape.gym:demotape/cup-v0")` without the import. `make(task_file)` makes one for a spec
file. Without gymnasium the import fails with one line naming the extra.
"""

from __future__ import annotations

from demotape.lab.gym import gymnasium as _gymnasium

_gymnasium()  # raises GymMissingError (an ImportError) naming the extra where gymnasium is missing

from demotape.lab.gym import (  # noqa: E402 (after the check above, which says what is missing)
    PIXELS,
    STATE,
    DemotapeEnv,
    GymConfig,
    InvalidActionError,
    env_id,
    make,
    register_envs,
)

ENV_IDS = tuple(register_envs())

__all__ = [
    "DemotapeEnv",
    "ENV_IDS",
    "GymConfig",
    "InvalidActionError",
    "PIXELS",
    "STATE",
    "env_id",
    "make",
    "register_envs",
]
