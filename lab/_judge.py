"""The judge of a sim trial, tick by tick: the goal held (a success), or with the stall rule the camera at rest
away from the goal (a failure, lab/stall.py); at the end, the verdict.

The hold is the teacher's (`robot.goal.hold_ticks`: the task's `hold_s` at the sim's rate), so a trial succeeds
on exactly the test that ended the demos it learned from.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from demotape.recorder import LoopStats
from demotape.robot import GoalSpec, Pose, SimRobot, at_goal
from demotape.robot.task.goal import hold_ticks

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
