"""The scripted teacher's skills: one per stage kind and tool (robot/skills/base.py says what a skill is).

`skill_for(stage, task)` picks a stage's skill: a view stage the camera servo (`ViewSkill`); the others the
skill registered for the stage's kind and the task's tool kind (`register`), so each behaviour lives in its
own module.
"""

from __future__ import annotations

from ..errors import RobotError
from ..task.spec import Task
from ..task.stages import Stage
from .base import Skill, SkillContext, SkillFactory, SkillStep
from .view import ViewSkill

_REGISTRY: dict[tuple[str, str | None], SkillFactory] = {("view", None): ViewSkill}


def register(kind: str, tool: str | None, factory: SkillFactory) -> None:
    """Makes `factory` the skill of stages of `kind` in tasks whose tool is `tool` (None: any tool)."""
    _REGISTRY[(kind, tool)] = factory


def _load() -> None:
    """Imports the skill modules (each registers itself)."""
    from . import pick, press, push  # noqa: F401


def skill_for(stage: Stage, task: Task) -> Skill:
    """The skill that teaches `stage` of `task`: the one registered for its kind and the task's tool kind, else
    for its kind and any tool; a `RobotError` naming both where none is."""
    _load()
    tool = None if task.tool is None else task.tool.kind
    factory = _REGISTRY.get((stage.kind, tool)) or _REGISTRY.get((stage.kind, None))
    if factory is None:
        known = ", ".join(sorted(f"{k}/{t or 'any'}" for k, t in _REGISTRY))
        raise RobotError(
            f"task {task.name!r}: no scripted teacher for stage {stage.name!r} (kind {stage.kind}, tool "
            f"{tool or 'none'}); the teacher knows {known}"
        )
    return factory(stage, task)


__all__ = ["Skill", "SkillContext", "SkillStep", "ViewSkill", "register", "skill_for"]
