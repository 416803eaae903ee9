"""The judge of a sim trial, tick by tick: the goal held (a success), or with the stall rule the camera at rest
away from the goal (a failure, lab/stall.py); at the end, the verdict. A task with `[[stage]]`s is judged by
`StageJudge` instead, on the world's state (`SimRobot.world_state()`): its stages in order.

The hold is the teacher's (`robot.goal.hold_ticks`: the task's `hold_s` at the sim's rate), so a trial succeeds
on exactly the test that ended the demos it learned from.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from demotape.recorder import LoopStats
from demotape.robot import GoalSpec, Pose, SimRobot, at_goal
from demotape.robot.task import Task
from demotape.robot.task.goal import hold_ticks
from demotape.robot.task.world import StageTracker, WorldState, stage_met

from .stall import StallWatch


class Verdict(NamedTuple):
    """How a trial ended.

    Attributes:
        success: the goal held for its hold time before the timeout.
        time_to_goal_s: when the hold was complete [s of session clock], on a success; else None.
        stalled_s: when the stall rule ended the trial [s of session clock], or None.
    """

    success: bool
    time_to_goal_s: float | None
    stalled_s: float | None


class TrialJudge:
    """Judges one trial from the camera pose of each tick (`done`), then gives its verdict (`verdict`).

    Args:
        there: the goal test of a camera pose (the sim's: `TrialJudge.in_sim`).
        hold_s: how long the goal must hold [s].
        rate_hz: the ticks' rate [Hz].
        stall_s: the stall rule's window [s], or None for no stall rule.
    """

    def __init__(
        self, there: Callable[[Pose], bool], hold_s: float, rate_hz: float, stall_s: float | None = None
    ) -> None:
        self._there = there
        self.rate_hz = rate_hz
        self.hold_ticks = hold_ticks(hold_s, rate_hz)
        self._stall = None if stall_s is None else StallWatch(round(stall_s * rate_hz))
        self.held = 0  # ticks in a row at the goal, up to now
        self.stalled = False

    @classmethod
    def in_sim(cls, sim: SimRobot, goal: GoalSpec, stall_s: float | None = None) -> TrialJudge:
        """The judge of a trial in `sim`: the goal test against its target where it stands, at its rate."""

        def there(pose: Pose) -> bool:
            return at_goal(pose, sim.target_position(), goal, sim.target_yaw())

        return cls(there, goal.hold_s, sim.rate_hz, stall_s)

    def done(self, pose: Pose) -> bool:
        """Judges one tick's camera pose; True ends the trial: the goal held, or the camera stalled away from it."""
        there = self._there(pose)
        self.held = self.held + 1 if there else 0
        if self.held >= self.hold_ticks:
            return True
        if self._stall is not None:
            if there:
                self._stall.clear()
            elif self._stall.still(pose):
                self.stalled = True
        return self.stalled

    def verdict(self, stats: LoopStats) -> Verdict:
        """The verdict of a trial whose loop did `stats` (ended by `done` where `stats.stopped_by_until`)."""
        success = stats.stopped_by_until and not self.stalled
        seconds = stats.ticks / self.rate_hz
        return Verdict(success, seconds if success else None, seconds if self.stalled else None)


class StageOutcome(NamedTuple):
    """One stage of a staged trial (a task with `[[stage]]`s).

    Attributes:
        name: the stage's name.
        kind: view, place, force or grasp.
        reached: its goal held for its hold time, after the stages before it.
        time_s: from the stage's start to its end [s of session clock], where reached; else None.
    """

    name: str
    kind: str
    reached: bool
    time_s: float | None


class StageJudge:
    """Judges one trial of a staged task from the world of each tick (`done`), then gives its verdict.

    The stages are stepped through by `robot.task.world.StageTracker`, the one goal test the teacher's demos
    and `demotape check` use: the trial succeeds when every stage's goal has held in order; it ends as a
    failure when a stage passes its `time_limit_s`, or by the stall rule: the camera (the flange) at rest
    (lab/stall.py) while the current stage's goal does not hold. A tick where the current stage's goal holds
    clears the stall window, so a press held still on its force goal is no stall.

    Args:
        task: the staged task.
        rate_hz: the ticks' rate [Hz].
        stall_s: the stall rule's window [s], or None for no stall rule.
    """

    def __init__(self, task: Task, rate_hz: float, stall_s: float | None = None) -> None:
        self.task = task
        self.rate_hz = rate_hz
        self.tracker = StageTracker(task, rate_hz)
        self._stall = None if stall_s is None else StallWatch(round(stall_s * rate_hz))
        self.stalled = False

    def done(self, stamp_ns: int, world: WorldState) -> bool:
        """Judges one tick's world at `stamp_ns` [ns]; True ends the trial: every stage done, a stage over its
        time limit, or the camera stalled away from the current stage's goal."""
        tracker = self.tracker
        stage = tracker.update(stamp_ns, world)
        if stage is None:  # done, or failed on a time limit
            return True
        if self._stall is not None:
            if stage_met(stage, self.task, world):
                self._stall.clear()
            elif self._stall.still(world.flange):
                self.stalled = True
        return self.stalled

    def verdict(self, stats: LoopStats) -> Verdict:
        """The verdict of a trial whose loop did `stats`: a success only where every stage was done."""
        success = self.tracker.done
        seconds = stats.ticks / self.rate_hz
        return Verdict(success, seconds if success else None, seconds if self.stalled else None)

    def stages(self) -> tuple[StageOutcome, ...]:
        """Each stage's outcome, in order."""
        out = []
        for stage, record in zip(self.tracker.stages, self.tracker.records, strict=True):
            start, end = record.start_ns, record.end_ns
            seconds = None if start is None or end is None else (end - start) / 1e9
            out.append(StageOutcome(stage.name, stage.kind, seconds is not None, seconds))
        return tuple(out)

    @property
    def stopped_at(self) -> str | None:
        """The stage a failed trial stopped at (over its time limit, stalled, or at the trial's timeout); None
        for a success."""
        stage = self.tracker.stage
        return None if stage is None else stage.name

    @property
    def stopped_by(self) -> str | None:
        """Why a failed trial stopped: "time_limit" (its stage's), "stall" or "timeout" (the trial's); None for
        a success."""
        if self.tracker.done:
            return None
        return "time_limit" if self.tracker.failed else "stall" if self.stalled else "timeout"
