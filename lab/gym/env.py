"""`DemotapeEnv`: a demotape task as a Gymnasium environment, its episodes deploy's trials (lab/gym/episode.py).

One `step` is one tick of deploy's loop at the sim's camera and control rate (30 Hz of session clock). Episode
k after `reset(seed=s)` is trial k of `demotape deploy --seed s` with the same poses, trials and condition
(`lab._trials.trial_order`); `reset()` without a seed runs the next one. The reward is 1 on the step the trial
succeeds and 0 otherwise; `info["is_success"]` is the trial's verdict (for a staged task: every stage done).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from demotape.robot import SimConfig, Task, TaskError, load_task
from demotape.robot.task.rig import WRIST_CAMERA

from .._trials import trial_order
from ..conditions import load_conditions
from ..errors import LabError
from ..poses import load_poses
from .config import RENDER_MODES, GymConfig
from .episode import Episode
from .spaces import PIXELS, action_space, check_action, layout, observation_space, observe


def load_env_task(ref: str) -> Task:
    """The task an env runs: a built-in name or a task TOML.

    Raises:
        LabError: it does not load (its lines say why).
    """
    try:
        return load_task(ref)
    except TaskError as err:
        raise LabError(str(err)) from err


class DemotapeEnv(gym.Env):
    """A demotape task as a Gymnasium env (docs/gym.md).

    Args:
        task: a built-in task's name or a task TOML.
        render_mode: None or "rgb_array" (the wrist camera's frame).
        **settings: the other `GymConfig` fields (poses, condition, trials, seed, camera_size, timeout_s,
            stall_s, target_xy, workspace, max_image_age_s, record_to).

    Raises:
        LabError: a bad setting, task, pose set or condition.
    """

    metadata = {  # noqa: RUF012 (gymnasium's own name and shape)
        "render_modes": list(RENDER_MODES),
        "render_fps": SimConfig().rate_hz,
    }

    def __init__(self, task: str = "cup", render_mode: str | None = None, **settings: Any) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise LabError(f"render_mode {render_mode!r}: choose None or {', '.join(RENDER_MODES)}")
        if settings.get("record_to") is not None:
            settings["record_to"] = Path(settings["record_to"])
        try:
            self.config = GymConfig(task=str(task), **settings)
        except TypeError as err:
            raise LabError(f"{err}; the settings are GymConfig's fields (docs/gym.md)") from None
        self.task = load_env_task(self.config.task)
        self.render_mode = render_mode
        poses = load_poses(self.config.poses, self.task)
        conditions = None if self.config.condition is None else load_conditions(self.config.condition, self.task)
        self.trials = trial_order(poses, self.config.trials, conditions)
        self.layout = layout(self.task, self.config.camera_size)
        self.observation_space = observation_space(self.task, self.layout)
        self.action_space = action_space(self.layout)
        self._seed, self._index = self.config.seed, -1
        self._episode: Episode | None = None
        self._frame: np.ndarray | None = None

    @property
    def task_description(self) -> str:
        """The task's one-line description (what LeRobot's evaluation hands a language-conditioned policy)."""
        return self.task.description

    @property
    def _name(self) -> str:
        return self.spec.id if self.spec is not None else f"demotape/{self.task.name}"

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Starts the next episode: with `seed`, the first trial of `deploy --seed seed` (with
        `seed_is_episode`, trial `seed` of the config's seed); without, the trial after the last (wrapping
        round after the last trial)."""
        super().reset(seed=seed)
        self._close_episode()
        if seed is not None and self.config.seed_is_episode:
            self._index = int(seed)
        elif seed is not None:
            self._seed, self._index = int(seed), 0
        else:
            self._index += 1
        condition, pose, trial = self.trials[self._index % len(self.trials)]
        keys = {"gym": json.dumps({"id": self._name, "config": replace(self.config, seed=self._seed).to_dict()})}
        self._episode = Episode(replace(self.config, seed=self._seed), self.task, pose, trial, condition, keys)
        return self._observe(self._episode.first), self._info(False)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One tick with `action` (the twist, then the gripper command where the task has a gripper).

        Raises:
            InvalidActionError: an action of the wrong shape, not finite, or outside the action space.
            ResetNeeded: no episode is running (call `reset`).
        """
        episode = self._episode
        if episode is None or episode.result is not None:
            raise gym.error.ResetNeeded(f"{self._name}: the episode is over (or not started): call reset()")
        checked = check_action(action, self.layout, self._name)
        obs, over = episode.step(checked)
        result = episode.result
        success = bool(result is not None and result.success)
        # The trial's own test ended it (the goal held, the stall rule, a stage's time limit): a termination;
        # its timeout is a truncation.
        terminated = bool(over and episode.loop.stopped_by_until)
        return self._observe(obs), float(success), terminated, over and not terminated, self._info(success)

    def render(self) -> np.ndarray | None:
        """The wrist camera's latest frame as the policy saw it (HWC uint8), with render_mode "rgb_array"."""
        if self.render_mode != "rgb_array":
            return None
        if self._frame is None:
            h, w = self.layout.cameras[WRIST_CAMERA]
            return np.zeros((h, w, 3), np.uint8)
        return self._frame.copy()

    def close(self) -> None:
        """Ends the episode in progress (a recorded one is finished as interrupted)."""
        self._close_episode()

    def _close_episode(self) -> None:
        episode, self._episode = self._episode, None
        if episode is not None:
            episode.close()

    def _observe(self, obs: Any) -> dict[str, Any]:
        out = observe(obs, self.layout)
        self._frame = out[PIXELS][WRIST_CAMERA]
        return out

    def _info(self, success: bool) -> dict[str, Any]:
        episode = self._episode
        assert episode is not None
        condition, pose, trial = self.trials[self._index % len(self.trials)]
        info: dict[str, Any] = {
            "is_success": success,
            "pose": pose.name,
            "trial": trial,
            "condition": None if condition is None else condition.name,
            "seed": self._seed,
        }
        if self.task.stages:
            info["stage"] = episode.stage()
        result = episode.result
        if result is not None:
            info.update(
                final_offset_m=result.final_offset_m,
                final_tilt_deg=result.final_tilt_deg,
                time_to_goal_s=result.time_to_goal_s,
                stalled_s=result.stalled_s,
                steps=result.steps,
                session=None if result.path is None else str(result.path),
            )
            if self.task.stages:
                info.update(stopped_at=result.stopped_at, stopped_by=result.stopped_by)
        return info
