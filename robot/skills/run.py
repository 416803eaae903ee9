"""One demo of a staged task as the teacher teaches it: the stages in order, each by its skill."""

from __future__ import annotations

from ..task.spec import Task
from ..task.world import StageTracker, WorldState
from . import skill_for
from .base import Skill, SkillContext, SkillStep


class StagedRun:
    """Steps one demo through `task`'s stages: the one goal test (`StageTracker`) says which stage the demo is
    in; that stage's skill (`skill_for`, started when the stage begins) gives the tick's intent.

    Args:
        task: the staged task.
        rate_hz: the control rate [Hz] (the tracker's holds are counted in its ticks).
    """

    def __init__(self, task: Task, rate_hz: float) -> None:
        self.task = task
        self.tracker = StageTracker(task, rate_hz)
        self.skill: Skill | None = None
        self._index = -1  # the stage whose skill runs

    @property
    def done(self) -> bool:
        """Every stage's goal has held, in order."""
        return self.tracker.done

    @property
    def failed(self) -> bool:
        """A stage ran past its time limit."""
        return self.tracker.failed

    def step(self, stamp_ns: int, world: WorldState, ctx: SkillContext) -> SkillStep | None:
        """The tracker updated with `world` at `stamp_ns` [ns]; the current stage's intent (None: done or
        failed)."""
        stage = self.tracker.update(stamp_ns, world)
        if stage is None:
            return None
        if self.tracker.current != self._index:
            self._index = self.tracker.current
            self.skill = skill_for(stage, self.task)
            self.skill.start(ctx, world)
        assert self.skill is not None
        return self.skill.step(ctx, world)
