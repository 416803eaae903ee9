"""The press skill: a force stage (`ForceGoal`) taught as a person presses a button with the tool and a joystick.

The person comes over the target (its highest face: a button's cap), brings the tool's tip down onto it, slower
the nearer it gets (they see how close it is), and once it touches, presses by aiming the tip a little below
where it is, the further the more the force shown (the wrist wrench) is short of the force they aim at: the
arm's speedL drive turns that into a force that builds while the stick is pushed and stays when it is let go.
Their reaction delay and the stick's lag (the teacher's joystick model) make the force overshoot and come back;
above the goal's range they back off harder. Near the aim the stick is in its deadzone and the arm holds still,
which is how the force holds for the stage's `hold_s`. Letting go is the next stage's, a view stage back above
the target: with the probe, `LetGoSkill` lifts the tip straight off the face first, slowly as it pressed, then
servos the camera to the view as `ViewSkill` does (at full stick straight away, the hand's tremor alone would
jab the pressed tip into the face).

What the person draws (from the teacher's generator, once per stage): the force aimed at, within the middle
fifth of the goal's range, and where on the face the tip comes down (a few millimetres off its centre).

Corrections: the target moved away from under the tip (a person moved it), or the tool pressing on something
else (the table) or the force far past the range: lift straight up to above the face, come over it again.

Nothing here imports MuJoCo: the skill reads the world state, the wrench samples and the task spec.
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np

from ..sim._tool import TOOL_OFFSET_M
from ..task.spec import SceneObject, Task
from ..task.stages import ForceGoal, Stage
from ..task.world import WorldState
from ..types import FloatArray, Wrench
from . import register
from .base import SkillContext, SkillStep
from .view import ViewSkill

DOWN = np.array([0.0, 0.0, -1.0])
HOVER_M = 0.04  # the tip's height over the face where the person stops coming over it and starts down [m]
BELOW_M = 0.005  # how far below the face the person aims the tip coming down [m]
SLOW_PER_S = 1.0  # coming down, the most speed [m/s] per metre of the tip's height over the face [1/s]
TOUCH_SPEED = 0.004  # the slowest the tip comes down, at the face [m/s]
PRESS_SPEED = 0.004  # the stick's full deflection pressing [m/s]: a fine, slow push
# How far below the tip the person aims per newton short of the aim [m/N]: with the arm's stiffness against
# the face (about 4.5 kN/m, the tool's soft contact) and the joystick's gain, the force closes on the aim with a
# time constant of about 0.75 s, long beside the person's 0.3 s of reaction delay and stick lag.
PRESS_M_PER_N = 2.5e-4
BACK_OFF = 3.0  # above the goal's range the person backs off this many times harder
OVER_N = 8.0  # a force this far above the range, or a push on anything else this hard, lifts the tool off [N]
OFF_FACE_M = 0.012  # the tip this far beyond the face's edge (the target moved): lift and come over it again [m]
AIM_SPREAD_M = 0.004  # std of where the tip comes down off the face's centre [m]
LET_GO_M = 0.015  # letting go, the tip rises this far off the face before the camera servo takes over [m]
LIFT_PER_S = 3.0  # letting go, the most speed [m/s] per metre the tip has risen [1/s]: off the face, briskly


class PressPhase(Enum):
    """Where the person is in pressing."""

    OVER = "over"  # coming over the face, the tip HOVER_M above it
    DOWN = "down"  # bringing the tip down onto it, slowing
    PRESS = "press"  # touching: the force loop
    LIFT = "lift"  # straight up off it, to come over it again


def top_face(obj: SceneObject) -> tuple[FloatArray, float, float]:
    """The object's highest face in its frame: its centre (x, y) [m], its height over the table [m] and the
    radius of the largest disc on it about that centre [m] (the part whose top is highest)."""
    best: tuple[FloatArray, float, float] | None = None
    for part in obj.parts:
        if part.shape == "box":
            top, radius = part.center[2] + part.size[2] / 2, min(part.size[0], part.size[1]) / 2
        elif part.shape == "cylinder":
            top, radius = part.center[2] + part.size[1] / 2, part.size[0]
        else:
            top, radius = part.center[2] + part.size[0], 0.0
        if best is None or top > best[1]:
            best = (np.array(part.center[:2], dtype=np.float64), float(top), float(radius))
    assert best is not None
    return best


def force_n(samples: tuple[Wrench, ...], latest: Wrench | None) -> float:
    """The force the person reads [N]: the magnitude of the mean of the samples since the last tick (the
    latest sample where there are none; 0 without a sensor)."""
    if samples:
        f = np.mean([(w.fx, w.fy, w.fz) for w in samples], axis=0)
    elif latest is not None:
        f = np.array([latest.fx, latest.fy, latest.fz])
    else:
        return 0.0
    return float(np.linalg.norm(f))


class PressSkill:
    """Presses the force goal's target with the task's tool (see the module docstring).

    Args:
        stage: a force stage.
        task: its task (the target's shape, the tool's length).
    """

    def __init__(self, stage: Stage, task: Task) -> None:
        assert isinstance(stage.goal, ForceGoal)
        self.goal = stage.goal
        obj = next(o for o in task.objects if o.name == self.goal.target)
        self._face_xy, self._face_z, self._face_r = top_face(obj)
        length = 0.0 if task.tool is None else task.tool.length
        self._tip = np.array([0.0, TOOL_OFFSET_M, length])  # the tip in the flange frame [m]
        self.phase = PressPhase.OVER
        self.aim_n = (self.goal.min_n + self.goal.max_n) / 2
        self._aim_xy = np.zeros(2)
        self.lifts = 0  # how often the person lifted off to come over the face again

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """Draws the force aimed at and where on the face the tip comes down."""
        lo, hi = self.goal.min_n, self.goal.max_n
        self.aim_n = float(ctx.rng.uniform(lo + 0.4 * (hi - lo), lo + 0.6 * (hi - lo)))
        spread = np.clip(ctx.rng.normal(0.0, AIM_SPREAD_M, 2), -2 * AIM_SPREAD_M, 2 * AIM_SPREAD_M)
        self._aim_xy = np.asarray(spread, dtype=np.float64)
        self.phase = PressPhase.OVER

    def face_point(self, world: WorldState) -> FloatArray:
        """Where the tip should come down [m], base frame: the face's centre where the target stands now, off by
        the drawn offset, at the face's height."""
        at = world.objects[self.goal.target]
        c, s = math.cos(at.yaw_rad), math.sin(at.yaw_rad)
        x, y = self._face_xy + self._aim_xy
        return np.array([at.position[0] + c * x - s * y, at.position[1] + s * x + c * y, at.position[2] + self._face_z])

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        """The setpoint for this tick (see the module docstring)."""
        rot = ctx.ee_rotation()
        flange = np.array(world.flange[:3], dtype=np.float64)
        tip = flange + rot @ self._tip
        face = self.face_point(world)
        force = force_n(ctx.wrench(), world.wrench)
        self.phase = self._next_phase(world, tip, face, force)
        if self.phase is PressPhase.LIFT:
            want = np.array([tip[0], tip[1], face[2] + HOVER_M])
            return self._flange_at(want, rot, flange, tip)
        if self.phase is PressPhase.OVER:
            return self._flange_at(face + np.array([0.0, 0.0, HOVER_M]), rot, flange, tip)
        if self.phase is PressPhase.DOWN:
            height = max(0.0, float(tip[2] - face[2]))
            speed = max(TOUCH_SPEED, SLOW_PER_S * height)
            return self._flange_at(face - np.array([0.0, 0.0, BELOW_M]), rot, flange, tip, speed)
        short = self.aim_n - force
        if force > self.goal.max_n:
            short *= BACK_OFF
        want = np.array([face[0], face[1], tip[2] - PRESS_M_PER_N * short])
        return self._flange_at(want, rot, flange, tip, PRESS_SPEED)

    def _next_phase(self, world: WorldState, tip: FloatArray, face: FloatArray, force: float) -> PressPhase:
        """The phase for this tick from what the person sees: the tip against the face, the force, the contact."""
        on = self.goal.target in world.touching
        off_face = math.hypot(*(tip[:2] - face[:2])) > self._face_r + OFF_FACE_M
        pushed = force > self.goal.max_n + OVER_N or (force > OVER_N and not on)
        phase = self.phase
        if phase in (PressPhase.DOWN, PressPhase.PRESS) and (pushed or (off_face and tip[2] < face[2] + HOVER_M / 2)):
            self.lifts += 1
            return PressPhase.LIFT
        if phase is PressPhase.LIFT:
            return PressPhase.OVER if tip[2] >= face[2] + 0.8 * HOVER_M else phase
        if phase is PressPhase.OVER and math.hypot(*(tip[:2] - face[:2])) < 0.006 and tip[2] < face[2] + 1.4 * HOVER_M:
            return PressPhase.DOWN
        if phase is PressPhase.DOWN and on:
            return PressPhase.PRESS
        if phase is PressPhase.DOWN and math.hypot(*(tip[:2] - face[:2])) > 0.015:
            return PressPhase.OVER
        if phase is PressPhase.PRESS and not on and force < 0.5:
            return PressPhase.DOWN  # lost the contact: come down again
        return phase

    def _flange_at(
        self, tip_at: FloatArray, rot: FloatArray, flange: FloatArray, tip: FloatArray, speed: float | None = None
    ) -> SkillStep:
        """The step that brings the tip to `tip_at` [m], the flange looking straight down (its turn about the
        vertical kept)."""
        return SkillStep(flange + (tip_at - tip), view=DOWN, speed=speed)


class LetGoSkill:
    """A view stage with the probe: `ViewSkill`, except that a stage that starts with the tool touching an object
    (the press just held) first lifts the tip straight up `LET_GO_M`, slowly off the face and faster as it
    clears it; without a touch at its start it is `ViewSkill` throughout."""

    def __init__(self, stage: Stage, task: Task) -> None:
        self.view = ViewSkill(stage, task)
        length = 0.0 if task.tool is None else task.tool.length
        self._tip = np.array([0.0, TOOL_OFFSET_M, length])
        self._from: float | None = None  # the tip's height when the stage began in contact [m]

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """Notes whether the tool touches something now, and where its tip is."""
        self.view.start(ctx, world)
        tip = np.array(world.flange[:3], dtype=np.float64) + ctx.ee_rotation() @ self._tip
        self._from = float(tip[2]) if world.touching else None

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        """Straight up off the face, then the camera servo."""
        if self._from is not None:
            flange = np.array(world.flange[:3], dtype=np.float64)
            risen = float((flange + ctx.ee_rotation() @ self._tip)[2]) - self._from
            if risen < LET_GO_M or world.touching:
                speed = max(TOUCH_SPEED, LIFT_PER_S * max(0.0, risen))
                return SkillStep(flange + np.array([0.0, 0.0, LET_GO_M - risen + BELOW_M]), view=DOWN, speed=speed)
            self._from = None
        return self.view.step(ctx, world)


register("force", None, PressSkill)
register("view", "probe", LetGoSkill)
