"""The view skill: the camera servoed to a view goal, as the teacher servos the cup task's camera."""

from __future__ import annotations

import numpy as np

from ..task.goal import GoalSpec
from ..task.spec import Task
from ..task.stages import Stage
from ..task.world import WorldState
from .base import SkillContext, SkillStep


class ViewSkill:
    """Aims the flange at the view goal's point for its target where it stands now (`GoalSpec.aim`), turned as
    the goal turns it (`GoalSpec.rotation`) or, where its yaw is free, only its axis onto the view."""

    def __init__(self, stage: Stage, task: Task) -> None:
        assert isinstance(stage.goal, GoalSpec)
        self.goal = stage.goal

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """Nothing to plan: the aim follows the target."""

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        at = world.objects[self.goal.target]
        position = np.array(at.position, dtype=np.float64)
        frame = self.goal.frame(position, at.yaw_rad)
        return SkillStep(
            self.goal.aim(position, at.yaw_rad), self.goal.rotation(frame), view=np.asarray(frame.view, dtype=float)
        )
