"""The grasp as a person does it with a joystick and a parallel gripper, shared by the pick-and-place skills.

`Grasper` takes one object from where it lies: over it with the gripper open, the fingers turned square to the
nearest pair of its faces (a box looks the same turned a quarter turn, so a person turns the least); down slowly
beside it; close and wait until both fingers hold it and the fingers have stopped; lift it. It corrects as a
person does: the object knocked or turned on the way down (up again, re-aimed), a close on nothing or an object
that slips out (open, up, approach again where it lies now).

The gripper's fingers hang along the flange's z, `TOOL_OFFSET_M` off its axis towards the flange's +y
(robot/sim/_tool.py), and close along the flange's x.
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np

from ..sim._tool import TOOL_OFFSET_M
from ..task.rig import ToolSpec
from ..task.spec import SceneObject
from ..task.world import WorldState
from ..types import FloatArray
from .base import SkillContext, SkillStep

APPROACH_M = 0.05  # the fingertips this far above the object's top before going down [m]
GRIP_Z_M = 0.015  # the fingertips this far above the table at the grasp [m]: below the object's middle
DESCEND_SPEED = 0.02  # going down beside the object [m/s]
LIFT_SPEED = 0.03  # lifting it [m/s]
AIM_SD_M = 0.003  # how far off the object's centre a person aims the fingers (std) [m]
AIM_MAX_M = 0.006
AT_M = 0.008  # a setpoint is reached within this [m] ...
AT_DEG = 4.0  # ... and this turn [deg]
BUMPED_M = 0.012  # the object moved this far while the fingers come down: knocked [m]
TURNED_DEG = 8.0  # or turned this much [deg]
SETTLED_M = 0.0005  # the fingers have stopped: the opening changed less than this in a tick [m]
SETTLED_TICKS = 3
CLOSE_S = 1.0  # a close that holds nothing after this long missed [s]
LOST_TICKS = 3  # the object not held for this many ticks in a row: it slipped out


class GraspPhase(Enum):
    """Where the grasp is."""

    APPROACH = "approach"
    DESCEND = "descend"
    CLOSE = "close"
    LIFT = "lift"
    REOPEN = "reopen"


def down_rotation(yaw_rad: float) -> FloatArray:
    """The flange looking straight down with its x axis (the fingers' closing axis) at `yaw_rad` [rad]."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def nearest_face_yaw(object_yaw: float, flange_rot: FloatArray) -> float:
    """The closing axis's yaw [rad] square to one of a box's four side faces turned `object_yaw` [rad]: the one
    nearest the flange's x axis now (the least turn of the wrist)."""
    now = math.atan2(float(flange_rot[1, 0]), float(flange_rot[0, 0]))
    quarter = math.pi / 2
    return now + (object_yaw - now + quarter / 2) % quarter - quarter / 2


def flange_for(tip: FloatArray, rot: FloatArray, tool: ToolSpec) -> FloatArray:
    """Where the flange is [m] with the fingertips' centre at `tip` [m] and the flange turned `rot`."""
    return np.asarray(tip - rot @ np.array([0.0, TOOL_OFFSET_M, tool.length]))


def tip_of(flange: FloatArray, rot: FloatArray, tool: ToolSpec) -> FloatArray:
    """The fingertips' centre [m] for the flange at `flange` [m], turned `rot`."""
    return np.asarray(flange + rot @ np.array([0.0, TOOL_OFFSET_M, tool.length]))


def turn_deg(a: FloatArray, b: FloatArray) -> float:
    """The angle between two rotations [deg]."""
    cos = (float(np.trace(a @ b.T)) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def height_of(obj: SceneObject) -> float:
    """How high an object's body stands [m] (a box's or cylinder's height, a sphere's diameter)."""
    body = obj.parts[0]
    return body.size[2] if body.shape == "box" else body.size[1] if body.shape == "cylinder" else 2 * body.size[0]


class Grasper:
    """Takes `target` from where it lies and lifts its base to `lift_to` [m] above the table (module docstring).

    Args:
        target: the scene object grasped.
        tool: the task's gripper.
        lift_to: how high the person lifts its base [m].
    """

    def __init__(self, target: SceneObject, tool: ToolSpec, lift_to: float) -> None:
        self.target, self.tool, self.lift_to = target, tool, lift_to
        self.phase = GraspPhase.APPROACH
        self.retries = 0  # approaches started again (knocked, missed, slipped)
        self._rot: FloatArray | None = None
        self._aim = np.zeros(2)
        self._seen: tuple[FloatArray, float] | None = None  # the object's pose when the fingers started down
        self._hold = np.zeros(3)  # the setpoint held while closing
        self._ticks = 0
        self._settled = 0
        self._lost = 0
        self._opening: float | None = None
        self._rise = 0.0  # the flange's height above the object's base while held [m]
        self._lifted = False

    @property
    def lifted(self) -> bool:
        """The object is held and its base has come within 1 cm of `lift_to`."""
        return self.phase is GraspPhase.LIFT and self._lost == 0 and self._lifted

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        """The intent for this tick."""
        self._ticks += 1
        phase = {
            GraspPhase.APPROACH: self._approach,
            GraspPhase.DESCEND: self._descend,
            GraspPhase.CLOSE: self._close,
            GraspPhase.LIFT: self._lift,
            GraspPhase.REOPEN: self._reopen,
        }[self.phase]
        return phase(ctx, world)

    def _go(self, phase: GraspPhase) -> None:
        self.phase, self._ticks, self._settled, self._lost = phase, 0, 0, 0

    def _object(self, world: WorldState) -> tuple[FloatArray, float]:
        at = world.objects[self.target.name]
        return np.array(at.position, dtype=np.float64), at.yaw_rad

    def _square(self, ctx: SkillContext, world: WorldState) -> None:
        """Turns the planned rotation square to the object's nearest faces where it has turned more than a
        degree or two from them (the physics jitters its yaw by less)."""
        _, yaw = self._object(world)
        if self._rot is None:
            self._rot = down_rotation(nearest_face_yaw(yaw, ctx.ee_rotation()))
            return
        planned = math.atan2(float(self._rot[1, 0]), float(self._rot[0, 0]))
        if abs(_wrap(nearest_face_yaw(yaw, self._rot) - planned)) > math.radians(2.0):
            self._rot = down_rotation(nearest_face_yaw(yaw, self._rot))

    def _tip_over(self, world: WorldState, z: float) -> FloatArray:
        """The fingertips' centre over the object's centre (the aim's offset in the object's frame) at `z` [m]."""
        pos, yaw = self._object(world)
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = c * self._aim[0] - s * self._aim[1], s * self._aim[0] + c * self._aim[1]
        return np.array([pos[0] + dx, pos[1] + dy, z])

    def _approach(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        if self._ticks == 1:  # where on the object the person aims, drawn once an approach
            self._aim = np.clip(ctx.rng.normal(0.0, AIM_SD_M, 2), -AIM_MAX_M, AIM_MAX_M)
        self._square(ctx, world)
        assert self._rot is not None
        pos, yaw = self._object(world)
        over = flange_for(self._tip_over(world, pos[2] + height_of(self.target) + APPROACH_M), self._rot, self.tool)
        here = world.flange.position
        target = over
        if here[2] < over[2] - 0.01 and float(np.linalg.norm((here - over)[:2])) > 0.03:
            target = np.array([here[0], here[1], over[2]])  # up first, clear of the object, then across
        elif float(np.linalg.norm(here - over)) < AT_M and turn_deg(ctx.ee_rotation(), self._rot) < AT_DEG:
            self._seen = (pos, yaw)
            self._go(GraspPhase.DESCEND)
        return SkillStep(target, self._rot, gripper=0.0)

    def _descend(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        assert self._rot is not None and self._seen is not None
        pos, yaw = self._object(world)
        moved = float(np.linalg.norm((pos - self._seen[0])[:2]))
        turned = math.degrees(abs(_wrap(yaw - self._seen[1])))
        if moved > BUMPED_M or turned > TURNED_DEG:
            self.retries += 1
            self._go(GraspPhase.APPROACH)  # knocked it: up, and aim again where it is now
            return self._approach(ctx, world)
        down = flange_for(self._tip_over(world, GRIP_Z_M), self._rot, self.tool)
        if float(np.linalg.norm(world.flange.position - down)) < 0.005:
            self._hold = down
            self._opening = world.gripper
            self._go(GraspPhase.CLOSE)
        return SkillStep(down, self._rot, gripper=0.0, speed=DESCEND_SPEED)

    def _close(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        opening = world.gripper if world.gripper is not None else 0.0
        still = self._opening is not None and abs(opening - self._opening) < SETTLED_M
        self._opening = opening
        self._settled = self._settled + 1 if still else 0
        if self.target.name in world.held and self._settled >= SETTLED_TICKS:
            pos, _ = self._object(world)
            self._rise = float(world.flange.position[2] - pos[2])
            self._go(GraspPhase.LIFT)
        elif self._ticks > CLOSE_S * ctx.rate_hz or (self._settled >= SETTLED_TICKS and opening < 0.005):
            self.retries += 1
            self._go(GraspPhase.REOPEN)  # closed on nothing
        return SkillStep(self._hold, self._rot, gripper=1.0)

    def _lift(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        pos, _ = self._object(world)
        self._lost = 0 if self.target.name in world.held else self._lost + 1
        if self._lost >= LOST_TICKS:
            self.retries += 1
            self._lifted = False
            self._go(GraspPhase.REOPEN)  # it slipped out
            return self._reopen(ctx, world)
        if pos[2] >= self.lift_to - 0.01:
            self._lifted = True
        up = np.array([self._hold[0], self._hold[1], self.lift_to + self._rise])
        return SkillStep(up, self._rot, gripper=1.0, speed=LIFT_SPEED)

    def _reopen(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        """Open, and up to the approach height where the flange is, before aiming again."""
        here = world.flange.position
        pos, _ = self._object(world)
        assert self._rot is not None
        top = flange_for(np.array([0.0, 0.0, pos[2] + height_of(self.target) + APPROACH_M]), self._rot, self.tool)
        up = np.array([here[0], here[1], max(float(top[2]), float(here[2]))])
        opened = world.gripper is None or world.gripper >= self.tool.stroke - 0.005
        if opened and here[2] >= top[2] - 0.01:
            self._go(GraspPhase.APPROACH)
        return SkillStep(up, self._rot, gripper=0.0)
