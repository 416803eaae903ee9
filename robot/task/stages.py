"""Goals on the world and the stages of a task (docs/tasks.md, "World goals and stages"): the types.

A task's trial is a list of stages in order (`[[stage]]`), each with one goal: the camera at a view (`view`,
today's `[goal]`: robot/task/goal.py), an object's base inside a region (`place`), a contact force in a range
on a named object (`force`), an object held between the gripper's fingers and lifted (`grasp`). A task
without `[[stage]]` has exactly one stage, its `[goal]` (`world.task_stages`).

The goal test that reads them is robot/task/world.py. Nothing here imports a simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

from .goal import GoalSpec

STAGE_KINDS = ("view", "place", "force", "grasp")


@dataclass(frozen=True)
class PlaceGoal:
    """An object's base inside a region, put down (not held by the gripper).

    Attributes:
        target: the scene object placed.
        center: the region's centre on the table, (x, y) [m], base frame (None: `inside` gives the region).
        size: the region's extents along x and y [m] (with `center`).
        inside: the other scene object whose footprint (its body's, in its frame) is the region; the object's
            base must also be at or above that object's base (None: `center` and `size` give it).
        tolerance_m: how far beyond the region's edge the base may be and still count [m].
        yaw_deg: the object's turn about the vertical that counts [deg] (None: any turn counts).
        yaw_tolerance_deg: largest difference from `yaw_deg` [deg].
        hold_s: how long the goal must hold [s].
        yaw_symmetry: the object looks the same turned by every 360 / yaw_symmetry degrees about the vertical
            (a square block: 4, a rectangular one: 2), so the yaw is compared with the nearest of those turns of
            `yaw_deg` (None: no symmetry, one turn counts).
    """

    target: str
    center: tuple[float, float] | None = None
    size: tuple[float, float] | None = None
    inside: str | None = None
    tolerance_m: float = 0.0
    yaw_deg: float | None = None
    yaw_tolerance_deg: float = 15.0
    hold_s: float = 0.4
    yaw_symmetry: int | None = None


@dataclass(frozen=True)
class ForceGoal:
    """A contact force on a named object: the tool touches it and the wrist sensor's force magnitude lies in
    [min_n, max_n]; the wrench decides the force, the sim's contacts which object is touched.

    Attributes:
        target: the scene object pressed (the surface).
        min_n: smallest force magnitude that counts [N] (> 0).
        max_n: largest force magnitude that counts [N].
        hold_s: how long the force must hold [s].
    """

    target: str
    min_n: float
    max_n: float
    hold_s: float = 1.0


@dataclass(frozen=True)
class GraspGoal:
    """An object held between the gripper's fingers (both touch it) with its base `lift_m` above the table top
    (where every scene object rests). Needs a gripper tool.

    Attributes:
        target: the scene object grasped.
        lift_m: how high its base must be above the table top [m].
        hold_s: how long the grasp must hold [s].
    """

    target: str
    lift_m: float = 0.05
    hold_s: float = 0.4


StageGoal = GoalSpec | PlaceGoal | ForceGoal | GraspGoal
_KIND_OF = {GoalSpec: "view", PlaceGoal: "place", ForceGoal: "force", GraspGoal: "grasp"}


@dataclass(frozen=True)
class Stage:
    """One stage of a task (`[[stage]]`): a name, its goal, its time limit.

    Attributes:
        name: unique among the task's stages.
        goal: its goal (the kind is the goal's type: `kind`).
        time_limit_s: the most time the stage may take from its start [s] (None: no limit of its own).
    """

    name: str
    goal: StageGoal
    time_limit_s: float | None = None

    @property
    def kind(self) -> str:
        """view, place, force or grasp."""
        return _KIND_OF[type(self.goal)]

    @property
    def hold_s(self) -> float:
        """How long its goal must hold [s]."""
        return self.goal.hold_s


def stage_to_dict(stage: Stage) -> dict[str, object]:
    """The stage in its `[[stage]]` layout as plain values: name, kind, its goal's keys (None left out; a view
    goal's own time limit too, the stage's being `time_limit_s`), its time limit where it has one."""
    out: dict[str, object] = {"name": stage.name, "kind": stage.kind}
    goal = stage.goal.to_dict() if isinstance(stage.goal, GoalSpec) else dict(vars(stage.goal))
    if isinstance(stage.goal, GoalSpec):
        goal.pop("time_limit_s")
    out.update({k: list(v) if isinstance(v, tuple) else v for k, v in goal.items() if v is not None})
    if stage.time_limit_s is not None:
        out["time_limit_s"] = stage.time_limit_s
    return out
