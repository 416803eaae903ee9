"""The Gymnasium env's settings (`GymConfig`), importable without gymnasium or MuJoCo: the fields a sim trial
takes from `DeployConfig` (`lab._sim_trial.TrialSettings`) under the same names and defaults, so an env made
with the defaults runs deploy's trials, plus which task, poses and condition it runs and where episodes go."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from demotape.robot.config import as_stored, check_camera_size

from ..config import DeployConfig, _check_stall
from ..errors import LabError

RENDER_MODES = ("rgb_array",)  # render() gives the wrist camera's frame as the policy saw it
_DEPLOY = DeployConfig(Path("-"), Path("-"))  # deploy's defaults, which an env's fields share


@dataclass(frozen=True)
class GymConfig:
    """Settings of one demotape Gymnasium env (`demotape.gym`; docs/gym.md).

    Attributes:
        task: a built-in task's name (`demotape tasks`) or a task TOML.
        poses: the start poses: one of the task's named sets ("default", "holdout") or a pose file, as
            `deploy --poses`.
        condition: the scene change every episode runs under: a set of the task's built-in condition file
            ("default", "holdout": its conditions in turn, as `deploy --conditions`), one condition of it by
            name, or a condition TOML file; None: the task's own scene.
        trials: trials per start pose, as `deploy --trials`: episode k runs deploy's trial k (condition, then
            pose, then trial), the episodes wrapping round after the last.
        seed: the seed of the episodes while `reset` is given none (`deploy --seed`).
        camera_size: the wrist camera's image size [px] (the task's other cameras keep their own sizes).
        timeout_s: session-clock time an episode may take [s] (None: the task's goal.time_limit_s).
        stall_s: an episode whose camera has stood still away from the goal this long ends as a failure
            (`DeployConfig.stall_s`, lab/stall.py; None: no stall rule).
        target_xy: the target's fixed position [m] (None: where the task's scene puts it).
        workspace: a safety workspace TOML (None: the task's own).
        max_image_age_s: a tick whose frame is older than this commands zero twist [s] (as deploy).
        record_to: every episode recorded as a deploy session in this folder (None: none recorded).
        seed_is_episode: `reset(seed=k)` runs episode k of `seed` (deploy's trial k) instead of episode 0 of
            seed k: for a caller that seeds every episode afresh (lerobot-eval seeds its rollouts
            start_seed, start_seed + 1, ...), so its episodes are deploy's trials in order.
    """

    task: str = "cup"
    poses: str | Path = "default"
    condition: str | None = None
    trials: int = _DEPLOY.trials
    seed: int = _DEPLOY.seed
    camera_size: int = _DEPLOY.camera_size
    timeout_s: float | None = None
    stall_s: float | None = _DEPLOY.stall_s
    target_xy: tuple[float, float] | None = None
    workspace: Path | None = None
    max_image_age_s: float = _DEPLOY.max_image_age_s
    record_to: Path | None = None
    seed_is_episode: bool = False

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise LabError(f"GymConfig.trials must be >= 1, got {self.trials}")
        if self.timeout_s is not None and not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise LabError(f"GymConfig.timeout_s must be > 0, got {self.timeout_s}")
        _check_stall("GymConfig", self.stall_s)
        check_camera_size("GymConfig.camera_size", self.camera_size, LabError)
        if not self.max_image_age_s > 0:
            raise LabError(f"GymConfig.max_image_age_s must be > 0, got {self.max_image_age_s}")

    @property
    def paced(self) -> bool:
        """An env steps as fast as its caller: never paced to the wall clock."""
        return False

    def to_dict(self) -> dict[str, Any]:
        """Plain values (a recorded episode's `gym_config` key)."""
        d = as_stored(asdict(self))
        for key in ("poses", "workspace", "record_to"):
            d[key] = None if d[key] is None else str(d[key])
        return d
