"""The env ids: `demotape/TASK-v0` for every built-in task (`demotape tasks`), registered in gymnasium's
registry with the task's time limit as the episode's `TimeLimit`, and `make` for any task, a spec file too."""

from __future__ import annotations

from typing import Any

from demotape.robot import SimConfig, builtin_names

from .._sim_trial import trial_ticks
from ._require import gymnasium

NAMESPACE = "demotape"
ENTRY_POINT = "demotape.lab.gym.env:DemotapeEnv"


def env_id(task_name: str) -> str:
    """The env id of a task: `demotape/NAME-v0`."""
    return f"{NAMESPACE}/{task_name}-v0"


def register_envs() -> list[str]:
    """Registers `demotape/TASK-v0` for every built-in task where not registered yet; returns the ids.

    Raises:
        GymMissingError: gymnasium is not installed.
    """
    from .env import load_env_task

    gym = gymnasium()
    ids = []
    for name in builtin_names():
        ids.append(env_id(name))
        if ids[-1] not in gym.registry:
            task = load_env_task(name)
            gym.register(ids[-1], ENTRY_POINT, max_episode_steps=_steps(task, None), kwargs={"task": name})
    return ids


def make(task: str, **kwargs: Any) -> Any:
    """A demotape env for `task`, a built-in task's name or a task TOML, through `gymnasium.make` (so with
    its wrappers: `TimeLimit` at the task's time limit, or at `timeout_s` where given).

    Args:
        task: a built-in name or a task file.
        **kwargs: `render_mode` and the `GymConfig` fields (docs/gym.md).

    Raises:
        LabError: the task does not load, or a bad setting.
        GymMissingError: gymnasium is not installed.
    """
    from .env import load_env_task

    gym = gymnasium()
    spec = load_env_task(task)
    steps = _steps(spec, kwargs.get("timeout_s"))
    if task in builtin_names():
        register_envs()
        return gym.make(env_id(task), max_episode_steps=steps, **kwargs)
    env_spec = gym.envs.registration.EnvSpec(
        env_id(spec.name), ENTRY_POINT, max_episode_steps=steps, kwargs={"task": str(task)}
    )
    return gym.make(env_spec, **kwargs)


def _steps(task: Any, timeout_s: float | None) -> int:
    """An episode's most steps: its trial's ticks (`trial_ticks`) at the sim's rate."""
    return trial_ticks(timeout_s, task.goal, SimConfig().rate_hz)
