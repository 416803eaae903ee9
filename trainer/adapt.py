"""A run's settings against its shard's task: a recipe's setting the task rules out is turned off and said so,
one asked for explicitly is refused (docs/trainer.md, "Tasks").

Today one setting depends on the task: `rotate90` turns an image by a quarter turn about the optical axis and
the twist with it, which shows the policy the view after a quarter yaw with the command the teacher would give
there. That holds only where the yaw about the optical axis is not part of the goal (`GoalSpec.yaw_matters`
False, as for the cup); where the goal fixes it, the turned image wants a yaw back that the turned label does
not have, so the augmentation would teach the wrong yaw. Nor where the task has a tool (`[tool]`: a pusher, a
probe, a gripper): the tool is fixed to the flange, in the same place in every wrist image, and a turned image
shows it where it never is, pointing a paddle's face or a gripper's closing axis a quarter turn off the block
or cube it was squared to.

`mirror` flips an image across the camera's x axis and mirrors the twist: the view in the world mirrored
across the plane of the camera's x and optical axes. That is a demonstration only where the target and its
goal are symmetric across that plane, which the task says (`goal.mirror`, checked against the target's shape
when the spec is read); on any other task a recipe's mirror is turned off and an asked-for one refused.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from demotape.robot.task.load import Task

from .config import TrainConfig
from .errors import TrainerError


def _rotate90_reason(task: Task) -> str | None:
    """Why a quarter turn is no demonstration on `task`; None where it is one."""
    if task.goal.yaw_matters:
        return (
            f"task {task.name}'s goal fixes the yaw about the optical axis (goal.yaw_axis); "
            "a quarter turn would teach the wrong yaw"
        )
    if task.tool is not None:
        return (
            f"task {task.name} has a tool ({task.tool.kind}) fixed in the wrist image; "
            "a quarter turn would show it where it never is, turned against what it was squared to"
        )
    return None


def adapt_to_task(config: TrainConfig, task: Task, say: Callable[[str], None]) -> tuple[TrainConfig, dict[str, str]]:
    """`config` fitted to the shard's `task`, and what was changed (setting -> why), for the checkpoint's meta.

    A setting the task rules out that came from a recipe (`config.from_recipe`) is turned off, with one line
    through `say`; one asked for explicitly raises.

    Raises:
        TrainerError: an explicitly asked setting the task rules out.
    """
    adapted: dict[str, str] = {}
    reason = _rotate90_reason(task)
    if config.rotate90 and reason is not None:
        if "rotate90" not in config.from_recipe:
            raise TrainerError(
                f"rotate90 was asked for, but {reason}: train this shard without --rotate90 (rotate90=False)"
            )
        config = replace(config, rotate90=False)
        adapted["rotate90"] = f"off: {reason}"
        say(f"rotate90 off (the recipe's quarter-turn augmentation): {reason}")
    if config.mirror and not task.goal.mirror:
        reason = (
            f"task {task.name}'s goal does not say its target and goal are mirror-symmetric (goal.mirror); "
            "a flipped image could teach a view the teacher never gives"
        )
        if "mirror" not in config.from_recipe:
            raise TrainerError(f"mirror was asked for, but {reason}: train this shard without --mirror (mirror=False)")
        config = replace(config, mirror=False)  # a recipe's mirror means "where the task's goal allows it"
    return config, adapted
