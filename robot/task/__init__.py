"""The task wing: a task as data (docs/tasks.md): its spec and checks, the goal tests (the camera's view, the
world's stages), the scene and its variation, and the built-in specs (builtin/*.toml). Imports no simulator."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .goal import GoalError, GoalSpec, at_goal, goal_error
    from .load import builtin_names, builtin_text, load_task, scene_from_dict, task_from_dict
    from .scene import CameraFx, Distractor, Light, Scene, Surface, VariationSpec
    from .scene_draw import blocks_view, draw_scene, object_footprints, view_lines
    from .spec import DEFAULT_TASK, StartPose, Task, TaskError
    from .stages import ForceGoal, GraspGoal, PlaceGoal, Stage
    from .world import ObjectPose, StageTracker, WorldState, stage_met, task_stages

__all__ = [
    "CameraFx",
    "DEFAULT_TASK",
    "Distractor",
    "ForceGoal",
    "GoalError",
    "GoalSpec",
    "GraspGoal",
    "Light",
    "ObjectPose",
    "PlaceGoal",
    "Scene",
    "Stage",
    "StageTracker",
    "StartPose",
    "Surface",
    "Task",
    "TaskError",
    "VariationSpec",
    "WorldState",
    "at_goal",
    "blocks_view",
    "builtin_names",
    "builtin_text",
    "draw_scene",
    "goal_error",
    "load_task",
    "object_footprints",
    "scene_from_dict",
    "stage_met",
    "task_from_dict",
    "task_stages",
    "view_lines",
]

__getattr__, __dir__ = exports(__name__, __file__)
