"""The goal's hold rule: how many ticks at the goal hold it for `hold_s`, at any rate."""

from __future__ import annotations

import math

import pytest

from demotape.robot import RobotError
from demotape.robot.task.goal import hold_ticks


@pytest.mark.parametrize(
    ("hold_s", "rate_hz", "ticks"),
    [(0.4, 30.0, 12), (0.4, 10.0, 4), (0.45, 10.0, 5), (0.4, 500.0, 200), (0.001, 500.0, 1), (0.0, 30.0, 0)],
)
def test_the_hold_is_the_fewest_ticks_whose_periods_reach_it(hold_s: float, rate_hz: float, ticks: int) -> None:
    assert hold_ticks(hold_s, rate_hz) == ticks


@pytest.mark.parametrize("rate_hz", [10.0, 30.0, 500.0])
def test_one_tick_fewer_would_not_reach_the_hold(rate_hz: float) -> None:
    period = 1.0 / rate_hz
    for ms in range(1, 2001, 7):
        n = hold_ticks(ms / 1000, rate_hz)
        assert n * period >= ms / 1000 > (n - 1) * period


def test_at_30_hz_it_is_the_teachers_count_for_every_hold() -> None:
    # The teacher released the button once `held_ticks * (1 / 30) >= hold_s`: the rule it now reads.
    for ms in range(1, 10001):
        hold = ms / 1000
        n = hold_ticks(hold, 30.0)
        assert n * (1 / 30) >= hold and not (n - 1) * (1 / 30) >= hold, hold


def test_at_30_hz_it_is_the_trials_old_count_but_where_rounding_split_the_two() -> None:
    # Trials held `ceil(hold_s * 30)` ticks. The two counts differ only where hold_s * 30 is a whole number that
    # float rounding puts on either side: on a 1 ms grid up to the task spec's 10 s, these five (0.4 s, every
    # task's, is not among them).
    split = [ms / 1000 for ms in range(1, 10001) if hold_ticks(ms / 1000, 30.0) != math.ceil(ms / 1000 * 30.0)]
    assert split == [3.7, 6.9, 7.4, 7.9, 8.3]


@pytest.mark.parametrize(("hold_s", "rate_hz"), [(-0.1, 30.0), (math.nan, 30.0), (math.inf, 30.0), (0.4, 0.0)])
def test_a_bad_hold_or_rate_is_refused(hold_s: float, rate_hz: float) -> None:
    with pytest.raises(RobotError):
        hold_ticks(hold_s, rate_hz)
