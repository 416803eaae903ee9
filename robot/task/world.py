"""The one goal test of a task's stages (robot/task/stages.py, docs/tasks.md "World goals and stages").

A pure function of a world snapshot (`WorldState`: what the sim knows, privileged: `SimRobot.world_state()`),
so the teacher, `demotape check` and deployment share it: `stage_met(stage, task, world)` says whether a
stage's goal holds now, and `StageTracker` steps through the stages in order on a stream of (stamp, world),
each goal held for its `hold_s` (`goal.hold_ticks`), each stage within its `time_limit_s`. Nothing here
imports a simulator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..types import Pose, Wrench
from .goal import GoalSpec, at_goal, hold_ticks
from .spec import SceneObject, Task
from .stages import ForceGoal, PlaceGoal, Stage

# How far above the table top an object's base may be and still rest on it [m] (a place goal on the table).
REST_M = 0.01


def task_stages(task: Task) -> tuple[Stage, ...]:
    """The task's stages in order: its `[[stage]]`s, or its `[goal]` as the one view stage "goal" (its time
    limit the goal's)."""
    if task.stages:
        return task.stages
    return (Stage("goal", task.goal, task.goal.time_limit_s),)


class ObjectPose(NamedTuple):
    """Where an object's base centre is [m], base frame, and its turn about the vertical [rad]."""

    position: tuple[float, float, float]
    yaw_rad: float


@dataclass(frozen=True)
class WorldState:
    """A snapshot of the world the goal test reads (privileged in the sim: `SimRobot.world_state()`).

    Attributes:
        objects: each scene object's pose, by name.
        flange: the flange pose, base frame.
        wrench: the wrist sensor's latest reading in tool0 [N, N m] (None: no sensor).
        gripper: the measured opening between the fingers [m] (None: no gripper).
        touching: the objects the tool (or a finger) is in contact with.
        held: the objects both fingers are in contact with.
    """

    objects: Mapping[str, ObjectPose]
    flange: Pose
    wrench: Wrench | None = None
    gripper: float | None = None
    touching: frozenset[str] = frozenset()
    held: frozenset[str] = frozenset()


def _angle_deg(a_rad: float, b_deg: float, symmetry: int | None = None) -> float:
    """|a - b| [deg], wrapped into [0, 180], or with an n-fold `symmetry` to the nearest of b's turns by
    360 / n degrees (into [0, 180 / n])."""
    period = 360.0 / (symmetry or 1)
    d = (math.degrees(a_rad) - b_deg + period / 2) % period - period / 2
    return abs(d)


def in_footprint(body: SceneObject, at: ObjectPose, x: float, y: float, margin_m: float) -> bool:
    """True when (x, y) [m], base frame, lies within `margin_m` of the footprint of `body`'s body geom standing
    at `at` (a box's rectangle, a cylinder's or sphere's disc, in its frame)."""
    part = body.parts[0]
    dx, dy = x - at.position[0], y - at.position[1]
    c, s = math.cos(at.yaw_rad), math.sin(at.yaw_rad)
    lx, ly = c * dx + s * dy, -s * dx + c * dy  # in the body's frame
    lx, ly = lx - part.center[0], ly - part.center[1]
    if part.shape == "box":
        return abs(lx) <= part.size[0] / 2 + margin_m and abs(ly) <= part.size[1] / 2 + margin_m
    return math.hypot(lx, ly) <= part.size[0] + margin_m


def _place_met(goal: PlaceGoal, task: Task, world: WorldState) -> bool:
    at = world.objects[goal.target]
    if goal.target in world.held:
        return False
    x, y, z = at.position
    if goal.inside is not None:
        other = next(o for o in task.objects if o.name == goal.inside)
        there = world.objects[goal.inside]
        inside = in_footprint(other, there, x, y, goal.tolerance_m) and z >= there.position[2]
    else:
        assert goal.center is not None and goal.size is not None
        half_x, half_y = goal.size[0] / 2 + goal.tolerance_m, goal.size[1] / 2 + goal.tolerance_m
        inside = abs(x - goal.center[0]) <= half_x and abs(y - goal.center[1]) <= half_y and z <= REST_M
    if not inside:
        return False
    return goal.yaw_deg is None or _angle_deg(at.yaw_rad, goal.yaw_deg, goal.yaw_symmetry) <= goal.yaw_tolerance_deg


def _force_met(goal: ForceGoal, world: WorldState) -> bool:
    if world.wrench is None or goal.target not in world.touching:
        return False
    w = world.wrench
    return goal.min_n <= math.sqrt(w.fx * w.fx + w.fy * w.fy + w.fz * w.fz) <= goal.max_n


def stage_met(stage: Stage, task: Task, world: WorldState) -> bool:
    """True when `stage`'s goal holds in `world` now (the hold is `StageTracker`'s).

    A view goal is `goal.at_goal` of the flange for the target's pose (bit for bit today's test); a place goal
    needs the object's base in the region (on the table: resting, within `REST_M` of its top; inside another
    object: within its footprint, at or above its base), its yaw within tolerance where one is given, and
    the object not held; a force goal the target touched and the force magnitude in range; a grasp goal the
    target held by both fingers with its base `lift_m` above the table top.
    """
    goal = stage.goal
    if isinstance(goal, GoalSpec):
        at = world.objects[goal.target]
        return at_goal(world.flange, np.array(at.position, dtype=np.float64), goal, at.yaw_rad)
    if isinstance(goal, PlaceGoal):
        return _place_met(goal, task, world)
    if isinstance(goal, ForceGoal):
        return _force_met(goal, world)
    return goal.target in world.held and world.objects[goal.target].position[2] >= goal.lift_m


@dataclass
class StageRecord:
    """One stage's times on the session clock [ns] (None: not yet)."""

    name: str
    start_ns: int | None = None
    end_ns: int | None = None


@dataclass
class StageTracker:
    """Steps through a task's stages in order on a stream of (stamp_ns, world).

    The stream comes at `rate_hz`, one snapshot a tick. The first stage starts at the first stamp; a stage
    ends (and the next starts, tested on the same snapshot) at the update where its goal has held for
    `goal.hold_ticks(hold_s, rate_hz)` updates in a row, the one hold rule the teacher's demo and a deploy
    trial end on (12 at 30 Hz for 0.4 s; at least one: a hold of 0 ends on the first update it holds). A
    stage that has not ended more than `time_limit_s` after its start (stamps) fails the run, which stops
    there (`failed`, `stopped_at`). The run is `done` when the last stage has ended.

    Args:
        task: the task (its objects, for a place goal inside another object).
        rate_hz: the stream's rate [Hz] (the control rate).
        stages: the stages (default: `task_stages(task)`).
    """

    task: Task
    rate_hz: float
    stages: tuple[Stage, ...] = ()
    records: list[StageRecord] = field(default_factory=list)
    current: int = 0
    failed: bool = False
    _held: int = 0

    def __post_init__(self) -> None:
        self.stages = self.stages or task_stages(self.task)
        self.records = [StageRecord(s.name) for s in self.stages]
        self._needed = [max(1, hold_ticks(s.hold_s, self.rate_hz)) for s in self.stages]

    @property
    def done(self) -> bool:
        """True once every stage's goal has held, in order."""
        return self.current >= len(self.stages)

    @property
    def stage(self) -> Stage | None:
        """The stage the run is in (None once done)."""
        return None if self.done else self.stages[self.current]

    @property
    def stopped_at(self) -> str | None:
        """The stage a failed run stopped at (None: not failed)."""
        return self.stages[self.current].name if self.failed else None

    def update(self, stamp_ns: int, world: WorldState) -> Stage | None:
        """Reads one snapshot at `stamp_ns` [ns]; returns the stage the run is in afterwards (None: done or
        failed). Stamps must not go back."""
        while not self.done and not self.failed:
            stage, record = self.stages[self.current], self.records[self.current]
            if record.start_ns is None:
                record.start_ns = stamp_ns
            if stage_met(stage, self.task, world):
                self._held += 1
                if self._held >= self._needed[self.current]:
                    record.end_ns, self._held = stamp_ns, 0
                    self.current += 1
                    continue  # the next stage starts now and is tested on the same snapshot
            else:
                self._held = 0
            limit = stage.time_limit_s
            if limit is not None and stamp_ns - record.start_ns > round(limit * 1e9):
                self.failed = True
            break
        return None if self.failed else self.stage
