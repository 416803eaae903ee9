"""The push skill: a block pushed across the table into a region with a pusher's flat paddle, as a person does it.

A place stage of a task whose tool is a pusher (`register("place", "pusher", PushSkill)`). The person plans a
line from the block through the region's centre and squares the paddle to the face the goal's yaw wants in
front (the block's face nearest the line, where the goal has no yaw): pushed on a flat face within the
friction cone, a turned block turns flush against the paddle and then slides without turning. Phases:

- *above*: the paddle over the point a few centimetres behind the block on the line, clear of its top, turned;
- *down*: lowered there to a height where the paddle meets the block's side and not the table;
- *push*: a carrot a little ahead of the block's back face along the line, slowly, slowing as the block nears
  the centre; the person watches the block: slid off the line, or turned against the paddle, it is a
  correction (*back*: the paddle backed off and lifted, then *above* again on the new line from where the
  block is now);
- *leave*: the block at the centre, the paddle backed off along its face's normal (nothing drags the block),
  and held there while the stage's goal holds.

The paddle's geometry comes from the task's `[tool]` and robot/sim/_tool.py (the paddle is `TOOL_OFFSET_M`
along the flange's +y; the flange's -y is the direction it pushes in, up in the wrist image, where the block
and the square ahead are seen).
"""

from __future__ import annotations

import math

import numpy as np

from ..sim._tool import TOOL_OFFSET_M
from ..task.spec import Task
from ..task.stages import PlaceGoal, Stage
from ..task.world import WorldState
from ..types import FloatArray
from . import register
from .base import SkillContext, SkillStep

PADDLE_HALF_M = 0.005  # the paddle's half-thickness (robot/sim/_tool.py's pusher) [m]
CLEAR_M = 0.025  # the paddle's lower edge this far above the block's top while it moves over it [m]
ARRIVED_M = 0.003  # the block this near the region's centre along the line: stop pushing [m]
OFF_LINE_M = 0.012  # the block this far off the push line: back off and push again on a new line [m]
TURNED_DEG = 10.0  # the block turned this much further against the paddle than it was square to it: the same
REACHED_M = 0.006  # a waypoint is reached within this [m] ...
TURNED_TO_DEG = 5.0  # ... with the paddle turned within this of its aim [deg]
SQUARE_MAX_DEG = 35.0  # push on the goal's face only while the line is within this of its normal (friction 1)
BACK_M = 0.03  # how far the paddle backs off the block [m]


def _flat(v: FloatArray) -> FloatArray:
    """`v`'s horizontal part, unit (x, y, 0)."""
    out = np.array([v[0], v[1], 0.0])
    return out / max(float(np.linalg.norm(out)), 1e-12)


def _wrap(angle: float, period: float) -> float:
    """`angle` wrapped into [-period / 2, period / 2) [rad]."""
    return (angle + period / 2) % period - period / 2


def paddle_rotation(normal: FloatArray) -> FloatArray:
    """The flange's rotation (3x3, base frame) that points the paddle's front face along `normal` (horizontal,
    unit): the flange's z down, its y along -normal (the paddle is on the flange's +y side, pushing to -y)."""
    y = -normal
    z = np.array([0.0, 0.0, -1.0])
    return np.column_stack([np.cross(y, z), y, z])


class PushSkill:
    """Pushes the place goal's target into its region (the region's centre: `center`, or the `inside` object's
    position) with the task's pusher: see the module docstring.

    Args:
        stage: a place stage.
        task: its task (a pusher tool; the target a box).
    """

    def __init__(self, stage: Stage, task: Task) -> None:
        assert isinstance(stage.goal, PlaceGoal) and task.tool is not None
        self.goal = stage.goal
        block = next(o for o in task.objects if o.name == self.goal.target)
        self.half = (block.parts[0].size[0] / 2, block.parts[0].size[1] / 2)
        self.height = block.parts[0].size[2]
        self.length = task.tool.length
        self.phase = "above"
        self.corrections = 0  # how many times the person backed off and pushed again

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """Draws the person's way of pushing (how fast, how far behind the block it comes down, how high) and
        plans the first line."""
        self.speed = float(ctx.rng.uniform(0.02, 0.03))  # [m/s]
        self.standoff = float(ctx.rng.uniform(0.03, 0.045))  # [m] behind the block's back face
        self.low = float(ctx.rng.uniform(0.01, 0.015))  # [m]: the paddle's lower edge above the table
        self._plan(world)

    def _center(self, world: WorldState) -> FloatArray:
        if self.goal.center is not None:
            return np.array([*self.goal.center, 0.0])
        assert self.goal.inside is not None
        x, y, _ = world.objects[self.goal.inside].position
        return np.array([x, y, 0.0])

    def _block(self, world: WorldState) -> tuple[FloatArray, float]:
        at = world.objects[self.goal.target]
        return np.array([at.position[0], at.position[1], 0.0]), at.yaw_rad

    def _plan(self, world: WorldState) -> None:
        """The line from the block through the region's centre, the paddle's face normal, the start of a push."""
        c = self._block(world)[0]
        self.origin, self.line = c, _flat(self._center(world) - c)
        self.normal = self.line
        if self.goal.yaw_deg is not None:
            # The goal's yaw wants one of the block's faces in front: square the paddle to the one nearest the line.
            line_angle = math.atan2(self.line[1], self.line[0])
            want = math.radians(self.goal.yaw_deg)
            face = want + _wrap(line_angle - want, math.pi / 2)
            if abs(_wrap(face - line_angle, 2 * math.pi)) <= math.radians(SQUARE_MAX_DEG):
                self.normal = np.array([math.cos(face), math.sin(face), 0.0])
        self.rotation = paddle_rotation(self.normal)
        self.phase = "above"
        self._least_turn = math.inf

    def _turn(self, yaw: float) -> float:
        """The block's turn from square to the paddle [rad] (its faces every 90 degrees)."""
        return _wrap(yaw - math.atan2(self.normal[1], self.normal[0]), math.pi / 2)

    def _extent(self, yaw: float) -> float:
        """The block's half-extent along the paddle's normal [m]."""
        phi = self._turn(yaw)
        return self.half[0] * abs(math.cos(phi)) + self.half[1] * abs(math.sin(phi))

    def _flange_for(self, face: FloatArray, lift: float) -> FloatArray:
        """The flange position that puts the paddle's front face centre at `face` (x, y) with its lower edge
        `lift` [m] above the table."""
        out = face + (TOOL_OFFSET_M - PADDLE_HALF_M) * self.normal
        out[2] = self.length + lift
        return out

    def _reached(self, ctx: SkillContext, world: WorldState, target: FloatArray) -> bool:
        here = np.asarray(world.flange.position, dtype=float)
        y = ctx.ee_rotation()[:, 1]
        turned = math.degrees(math.acos(float(np.clip(np.dot(y, -self.normal), -1.0, 1.0))))
        return float(np.linalg.norm(here - target)) < REACHED_M and turned < TURNED_TO_DEG

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        """The tick's aim for the phase the push is in (module docstring)."""
        c, yaw = self._block(world)
        high = self.height + CLEAR_M
        if self.phase in ("above", "down"):
            behind = self.origin - self.normal * (self._extent(yaw) + self.standoff)
            target = self._flange_for(behind, high if self.phase == "above" else self.low)
            if self._reached(ctx, world, target):
                self.phase = "down" if self.phase == "above" else "push"
            speed = None if self.phase == "above" else self.speed
            return SkillStep(target, self.rotation, speed=speed)
        if self.phase == "push":
            return self._push(world, c, yaw)
        if self.phase == "back" and self._reached(ctx, world, self._back_to):
            self.phase = "lift"
        if self.phase == "lift":
            up = self._back_to.copy()
            up[2] = self.length + high
            if self._reached(ctx, world, up):
                self._plan(world)
                return self.step(ctx, world)
            return SkillStep(up, self.rotation)
        return SkillStep(self._back_to, self.rotation, speed=self.speed)  # back, leave: off the block, held

    def _push(self, world: WorldState, c: FloatArray, yaw: float) -> SkillStep:
        """The carrot ahead of the block's back face along the line; a correction or the end where it is due."""
        along = float(np.dot(c - self.origin, self.line))
        off = c - self.origin - along * self.line
        remaining = float(np.dot(self._center(world) - c, self.line))
        turn = abs(self._turn(yaw))
        if self.goal.target in world.touching:
            self._least_turn = min(self._least_turn, turn)
        turned = turn > self._least_turn + math.radians(TURNED_DEG)
        if remaining <= ARRIVED_M:
            return self._back_off(world, "leave")
        if float(np.linalg.norm(off)) > OFF_LINE_M or turned:
            self.corrections += 1
            return self._back_off(world, "back")
        lead = min(0.015, remaining)
        on_line = self.origin + along * self.line
        face = on_line - self.normal * self._extent(yaw) + lead * self.line
        slow = min(self.speed, max(0.008, 0.5 * remaining + 0.005))  # slower as the block nears the centre
        return SkillStep(self._flange_for(face, self.low), self.rotation, speed=slow)

    def _back_off(self, world: WorldState, phase: str) -> SkillStep:
        """Starts backing the paddle off the block along its face's normal (then, for a correction, lifting)."""
        self.phase = phase
        self._back_from = np.asarray(world.flange.position, dtype=float)
        self._back_to = self._back_from - BACK_M * self.normal
        return SkillStep(self._back_to, self.rotation, speed=self.speed)


register("place", "pusher", PushSkill)
