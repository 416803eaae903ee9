"""What a scripted teacher's skill is: the setpoint a person steers the arm to, one stage at a time.

A staged task's demo (`[[stage]]`, robot/task/stages.py) is taught one stage after another; each stage's goal
kind and the task's tool pick a skill (`robot.skills.skill_for`). A skill is the person's intent: where the
flange should be now and how it should be turned (`SkillStep`), from what the person sees (the sim's
privileged world state, as the teacher sees the cup today, and the wrist sensor's wrench). The scripted
teacher steers to it through its joystick model (reaction delay, stick lag, tremor, deadzone, saturation), so
a skill never commands a twist itself and its path is a person's, not a planner's: it moves its setpoint as a
person moves their aim (behind the block, along the line, down until it touches) and re-plans when what it sees
says the last move did not work (the block turned, the cube slipped).

Nothing here imports MuJoCo: a skill reads the sim through `SkillContext`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from ..task.spec import Task
from ..task.stages import Stage
from ..task.world import WorldState
from ..types import FloatArray, Wrench


class SkillStep(NamedTuple):
    """A skill's intent for one tick.

    Attributes:
        position: where the flange should be [m], base frame.
        rotation: how the flange should be turned (3x3, base frame); None: only its z axis turned onto `view`
            (the turn about it left as it is), or, with `view` None too, the rotation left as it is.
        view: the direction the flange's z axis should point (unit, base frame), with `rotation` None.
        gripper: the gripper command, 0 open .. 1 closed (None: as it was; no gripper: ignored).
        speed: the most linear speed the person steers at now [m/s] (None: the teacher's full-stick speed):
            a person slows down near contact.
    """

    position: FloatArray
    rotation: FloatArray | None = None
    view: FloatArray | None = None
    gripper: float | None = None
    speed: float | None = None


@dataclass(frozen=True)
class SkillContext:
    """What a skill may read of the world besides the world state, and its own random stream.

    Attributes:
        task: the task taught.
        rate_hz: the control rate [Hz].
        rng: the teacher's generator (a skill draws its person-like variation from it: the point behind the block
            it aims at, how hard it presses within the range).
        ee_rotation: the flange's rotation now (3x3, base frame).
        wrench: the wrist sensor's readings since the last tick, newest last (tool0 frame [N, N m]; empty without
            a sensor).
    """

    task: Task
    rate_hz: float
    rng: np.random.Generator
    ee_rotation: Callable[[], FloatArray]
    wrench: Callable[[], tuple[Wrench, ...]]


class Skill(Protocol):
    """One stage's teaching behaviour: `start` once when the stage begins, then `step` once a tick."""

    def start(self, ctx: SkillContext, world: WorldState) -> None:
        """The stage begins with the world as `world`."""
        ...

    def step(self, ctx: SkillContext, world: WorldState) -> SkillStep:
        """The intent for this tick, the world being `world`."""
        ...


SkillFactory = Callable[[Stage, Task], Skill]
