"""Pick and place with a gripper (the built-in task pick-place, examples/tasks/stack.toml): three skills.

- a grasp stage (`GraspSkill`): the object taken from where it lies and lifted (robot/skills/_grasp.py says
  how a person does it and corrects it);
- a view stage after a grasp (`CarrySkill`): the object carried, the arm up to the view's height first and
  then across, the gripper closed; where it slips out on the way, it is grasped again where it fell;
- a place stage (`PlaceSkill`): over a point near the region's middle, down until the object's base is just
  above the region's top, open, up again; an object that slipped out before or did not land in the region is
  grasped again where it lies.

Each is registered for the task's tool kind "gripper" (a view stage not after a grasp stays `ViewSkill`).
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np

from ..task.goal import GoalSpec
from ..task.rig import ToolSpec
from ..task.spec import SceneObject, Task
from ..task.stages import GraspGoal, PlaceGoal, Stage
from ..task.world import WorldState, stage_met
from ..types import FloatArray
from . import register
from ._grasp import LOST_TICKS, Grasper, flange_for, height_of, tip_of, turn_deg
from .base import Skill, SkillContext, SkillStep
from .view import ViewSkill

LIFT_EXTRA_M = (0.02, 0.04)  # a person lifts the object this much higher than the grasp goal needs [m]
CLEAR_M = 0.04  # carried, the object's base passes this far above the tallest thing it goes over [m]
RELEASE_M = 0.012  # let go with the object's base this far above the region's top [m]
LOWER_SPEED = 0.03  # putting it down [m/s]
AIM_SD_M = 0.012  # how far from the region's middle a person puts it down (std) [m]
MISSED_S = 0.6  # let go, not in the region this long after: picked up again [s]


def _object(task: Task, name: str) -> SceneObject:
    return next(o for o in task.objects if o.name == name)


def _gripper(task: Task) -> ToolSpec:
    assert task.tool is not None and task.tool.kind == "gripper"
    return task.tool


def _top(obj: SceneObject) -> float:
    """The highest point of an object's geoms above its base [m]."""
    tops = []
    for part in obj.parts:
        half = part.size[2] / 2 if part.shape == "box" else part.size[1] / 2 if part.shape == "cylinder" else 0.0
        tops.append(part.center[2] + half + (part.size[0] if part.shape == "sphere" else 0.0))
    return max(tops)


def _held_rotation(ctx: SkillContext) -> FloatArray:
    """The flange's rotation now with its z axis turned straight down (the yaw the grasp chose kept)."""
    rot = ctx.ee_rotation()
    x = np.array([rot[0, 0], rot[1, 0], 0.0])
    yaw = math.atan2(float(x[1]), float(x[0]))
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


class GraspSkill:
    """A grasp stage: the object grasped where it lies and lifted a little above the goal's `lift_m`."""

    def __init__(self, stage: Stage, task: Task) -> None:
        assert isinstance(stage.goal, GraspGoal)
        self.goal, self.task = stage.goal, task
        self.grasper: Grasper | None = None

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """A new grasp, lifted to a height the person picks."""
        lift_to = self.goal.lift_m + float(ctx.rng.uniform(*LIFT_EXTRA_M))
        self.grasper = Grasper(_object(self.task, self.goal.target), _gripper(self.task), lift_to)

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        assert self.grasper is not None
        return self.grasper.step(ctx, world)


class CarrySkill:
    """A view stage after a grasp stage: the grasped object carried to the view (up first, then across), the
    gripper closed; grasped again where it lies if it slips out.

    Args:
        stage: the view stage.
        task: the task.
        carried: the object the grasp before took.
    """

    def __init__(self, stage: Stage, task: Task, carried: str) -> None:
        assert isinstance(stage.goal, GoalSpec)
        self.goal, self.task = stage.goal, task
        self.carried = _object(task, carried)
        self.grasper: Grasper | None = None
        self._lost = 0

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """Nothing to plan: the aim follows the view's target."""

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        self._lost = 0 if self.carried.name in world.held else self._lost + 1
        if self.grasper is None and self._lost >= LOST_TICKS:
            lift_to = _carry_base(self.task, self.carried, world)
            self.grasper = Grasper(self.carried, _gripper(self.task), lift_to)
        if self.grasper is not None:
            if not self.grasper.lifted:
                return self.grasper.step(ctx, world)
            self.grasper = None  # held again: on with the carry
        at = world.objects[self.goal.target]
        position = np.array(at.position, dtype=np.float64)
        aim = self.goal.aim(position, at.yaw_rad)
        here = world.flange.position
        if here[2] < aim[2] - 0.02 and float(np.linalg.norm((aim - here)[:2])) > 0.03:
            aim = np.array([here[0], here[1], aim[2]])  # up first, over what stands in the way
        return SkillStep(aim, _held_rotation(ctx), gripper=1.0)


def _carry_base(task: Task, carried: SceneObject, world: WorldState) -> float:
    """How high the carried object's base goes [m]: `CLEAR_M` over the tallest other object."""
    tallest = max((world.objects[o.name].position[2] + _top(o) for o in task.objects if o is not carried), default=0)
    return float(tallest) + CLEAR_M


class _Place(Enum):
    OVER = "over"
    LOWER = "lower"
    RELEASE = "release"
    RISE = "rise"


class PlaceSkill:
    """A place stage: the held object over a point near the region's middle, down, let go, up; grasped again
    where it lies when it is not held before it is let go, or not in the region after."""

    def __init__(self, stage: Stage, task: Task) -> None:
        assert isinstance(stage.goal, PlaceGoal)
        self.stage, self.goal, self.task = stage, stage.goal, task
        self.placed = _object(task, self.goal.target)
        self.tool = _gripper(task)
        self.phase = _Place.OVER
        self.grasper: Grasper | None = None
        self._aim = np.zeros(2)
        self._ticks = 0
        self._lost = 0
        self._rise = 0.0  # the flange's height above the object's base while held [m]
        self._hold: FloatArray | None = None  # the setpoint held while letting go, and after

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """The point it is put down at, drawn near the region's middle."""
        self._aim = ctx.rng.normal(0.0, AIM_SD_M, 2)
        if stage_met(self.stage, self.task, world):
            self._go(_Place.RISE)  # already there (it fell in on the way)

    def _go(self, phase: _Place) -> None:
        self.phase, self._ticks = phase, 0
        if phase is _Place.RISE:
            self._hold = None

    def _region(self, world: WorldState) -> tuple[FloatArray, float, float]:
        """The region's middle (x, y) [m], its top's height [m] and the half of its smaller side [m]."""
        if self.goal.inside is None:
            assert self.goal.center is not None and self.goal.size is not None
            return np.array(self.goal.center), 0.0, min(self.goal.size) / 2
        other = _object(self.task, self.goal.inside)
        at = world.objects[other.name]
        body = other.parts[0]
        c, s = math.cos(at.yaw_rad), math.sin(at.yaw_rad)
        mid = np.array([at.position[0] + c * body.center[0] - s * body.center[1], at.position[1]])
        mid[1] += s * body.center[0] + c * body.center[1]
        half = min(body.size[:2]) / 2 if body.shape == "box" else body.size[0]
        return mid, at.position[2] + body.center[2] + height_of(other) / 2, half

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        self._ticks += 1
        held = self.placed.name in world.held
        self._lost = 0 if held else self._lost + 1
        if self.grasper is not None:
            if not self.grasper.lifted:
                return self.grasper.step(ctx, world)
            self.grasper = None
            self._go(_Place.OVER)
        if self.phase in (_Place.OVER, _Place.LOWER) and self._lost >= LOST_TICKS:
            if stage_met(self.stage, self.task, world):
                self._go(_Place.RISE)  # it fell where it was meant to go
            else:
                return self._regrasp(ctx, world)
        missed = self.phase is _Place.RISE and not held and self._ticks > MISSED_S * ctx.rate_hz
        if missed and not stage_met(self.stage, self.task, world):
            return self._regrasp(ctx, world)
        return {
            _Place.OVER: self._over,
            _Place.LOWER: self._lower,
            _Place.RELEASE: self._release,
            _Place.RISE: self._up,
        }[self.phase](ctx, world)

    def _regrasp(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        self.grasper = Grasper(self.placed, self.tool, _carry_base(self.task, self.placed, world))
        return self.grasper.step(ctx, world)

    def _drop_tip(self, world: WorldState) -> FloatArray:
        """Where the fingertips' centre goes over the region (xy) [m]."""
        mid, _, half = self._region(world)
        room = max(0.0, half - height_of(self.placed) / 2 - 0.02)
        return mid + np.clip(self._aim, -room, room)

    def _over(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        rot = _held_rotation(ctx)
        here = world.flange.position
        pos = np.array(world.objects[self.placed.name].position)
        self._rise = float(here[2] - pos[2])
        safe = _carry_base(self.task, self.placed, world) + self._rise
        tip = tip_of(here, rot, self.tool)
        xy = self._drop_tip(world)
        target = flange_for(np.array([xy[0], xy[1], tip[2]]), rot, self.tool)
        target[2] = max(float(here[2]), safe)
        if here[2] < safe - 0.01 and float(np.linalg.norm(target[:2] - here[:2])) > 0.03:
            target = np.array([here[0], here[1], safe])  # up first, over the walls
        elif float(np.linalg.norm(tip[:2] - xy)) < 0.01 and turn_deg(ctx.ee_rotation(), rot) < 5.0:
            self._go(_Place.LOWER)
        return SkillStep(target, rot, gripper=1.0)

    def _lower(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        rot = _held_rotation(ctx)
        _, top, _ = self._region(world)
        xy = self._drop_tip(world)
        here = world.flange.position
        target = flange_for(np.array([xy[0], xy[1], 0.0]), rot, self.tool)
        target[2] = top + RELEASE_M + self._rise
        self._hold = target
        if abs(float(here[2] - target[2])) < 0.005:
            self._go(_Place.RELEASE)
        return SkillStep(target, rot, gripper=1.0, speed=LOWER_SPEED)

    def _release(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        assert self._hold is not None
        out = SkillStep(self._hold, _held_rotation(ctx), gripper=0.0)
        opened = world.gripper is None or world.gripper >= self.tool.stroke - 0.005
        if opened or self._ticks > ctx.rate_hz:
            self._go(_Place.RISE)
        return out

    def _up(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        """Straight up until the fingertips are `CLEAR_M` over the tallest object, and wait there."""
        here = world.flange.position
        if self._hold is None:
            clear = _carry_base(self.task, self.placed, world) + self.tool.length
            self._hold = np.array([here[0], here[1], max(float(here[2]), clear)])
        return SkillStep(self._hold, _held_rotation(ctx), gripper=0.0)


def _view_or_carry(stage: Stage, task: Task) -> Skill:
    """A gripper task's view stage: the carry where the last grasp or place stage before it is a grasp (its
    object is held), else the view skill."""
    before = task.stages[: task.stages.index(stage)] if stage in task.stages else ()
    last = next((s for s in reversed(before) if s.kind in ("grasp", "place")), None)
    if last is not None and isinstance(last.goal, GraspGoal):
        return CarrySkill(stage, task, last.goal.target)
    return ViewSkill(stage, task)


register("grasp", "gripper", GraspSkill)
register("place", "gripper", PlaceSkill)
register("view", "gripper", _view_or_carry)
