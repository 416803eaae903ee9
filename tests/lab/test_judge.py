"""The trial judge: the goal held for its hold ticks at the trial's rate, the stall rule, and the verdict."""

from __future__ import annotations

import numpy as np
import pytest

from demotape.lab._judge import TrialJudge, Verdict
from demotape.recorder import LoopStats
from demotape.robot import Pose

GOAL = Pose(0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0)  # the one pose the test judges as at the goal
AWAY = Pose(0.5, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0)


def _judge(hold_s: float = 0.4, rate_hz: float = 10.0, stall_s: float | None = None) -> TrialJudge:
    return TrialJudge(lambda pose: pose == GOAL, hold_s, rate_hz, stall_s)


def _stats(ticks: int, stopped_by_until: bool) -> LoopStats:
    return LoopStats(ticks, 0, 0, 0, 0, 1.0, np.zeros(ticks), False, stopped_by_until)


def test_a_hold_interrupted_starts_again_and_ends_the_trial_once_whole() -> None:
    judge = _judge()  # 0.4 s at 10 Hz: 4 ticks in a row
    assert judge.hold_ticks == 4
    ticks = [GOAL] * 3 + [AWAY] + [GOAL] * 4
    assert [judge.done(p) for p in ticks] == [False] * 7 + [True]
    assert judge.held == 4 and not judge.stalled
    assert judge.verdict(_stats(len(ticks), True)) == Verdict(True, 0.8, None)


def test_the_hold_counts_ticks_at_the_trials_rate() -> None:
    judge = _judge(rate_hz=500.0)
    assert judge.hold_ticks == 200
    assert [judge.done(GOAL) for _ in range(200)] == [False] * 199 + [True]


def test_a_camera_at_rest_away_from_the_goal_stalls_the_trial_as_a_failure() -> None:
    judge = _judge(stall_s=0.3)  # a window of 3 ticks
    assert [judge.done(AWAY) for _ in range(3)] == [False, False, True]
    assert judge.stalled
    assert judge.verdict(_stats(3, True)) == Verdict(False, None, pytest.approx(0.3))


def test_at_rest_at_the_goal_is_no_stall_and_a_trial_without_the_rule_never_stalls() -> None:
    judge = _judge(hold_s=10.0, stall_s=0.3)
    assert not any(judge.done(GOAL) for _ in range(20))  # at the goal: the window is cleared every tick
    assert [judge.done(AWAY) for _ in range(3)] == [False, False, True]  # away: judged from the first tick away
    ruleless = _judge(stall_s=None)
    assert not any(ruleless.done(AWAY) for _ in range(100)) and not ruleless.stalled


def test_a_trial_that_ran_to_its_timeout_failed_without_a_time() -> None:
    judge = _judge()
    for _ in range(10):
        judge.done(AWAY)
    assert judge.verdict(_stats(10, False)) == Verdict(False, None, None)
