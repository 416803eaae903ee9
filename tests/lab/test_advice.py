"""The advisor's rule: when it says "enough", what it says, and how often it stops a teacher too early.

The rule is fixed before any learner ran (docs/lab.md): two checkpoints in a row at >= 17/18. Its operating
characteristic is computed here exactly (binomial): a policy whose true success is p passes one 18-trial
estimate with P(X >= 17 | p), two independent ones with its square.
"""

from __future__ import annotations

import math

import pytest

from demotape.lab.advice import AdviceRule, Estimate, advise, enough_at
from demotape.lab.errors import LabError


def _curve(successes: list[int], trials: int = 18, every: float = 2.0) -> list[Estimate]:
    return [Estimate(every * (k + 1), 0.5, s, trials) for k, s in enumerate(successes)]


def test_enough_takes_two_good_checkpoints_in_a_row() -> None:
    assert enough_at(_curve([4, 12, 17, 15, 18, 17, 18])) == 12.0  # 17 at 6, broken at 8, then 10 and 12
    assert enough_at(_curve([18, 18])) == 4.0
    assert enough_at(_curve([18, 16, 18, 16])) is None  # never two in a row
    assert enough_at(_curve([18, 18]), AdviceRule(stable=1)) == 2.0
    assert enough_at(_curve([9, 9], trials=9)) == 4.0  # the bar is a share: 9 of 9 where 9 trials ran
    assert enough_at(_curve([8, 9], trials=9)) is None  # 8/9 = 89% < 17/18


def test_the_reason_is_one_line_that_says_what_it_saw() -> None:
    enough = advise(_curve([15, 17, 18]))
    assert enough.enough and enough.word == "enough"
    assert enough.reason == "success 15/18 -> 18/18 over the last 4 min; >= 17/18 for 2 checkpoints in a row: enough"
    wait = advise(_curve([12, 17]))
    assert not wait.enough and wait.word == "keep going"
    assert wait.reason == (
        "success 17/18 (95% 74-99%) at 4 min; needs >= 17/18 for 2 checkpoints in a row; 1 of 2 in a row so far: "
        "keep going"
    )
    assert "\n" not in wait.reason and "in a row so far" not in advise(_curve([17, 12])).reason


def test_without_a_success_estimate_the_validation_curve_decides_and_says_so() -> None:
    def losses(values: list[float]) -> list[Estimate]:
        return [Estimate(2.0 * (k + 1), v) for k, v in enumerate(values)]

    assert not advise(losses([0.9, 0.5])).enough  # too short to say
    assert not advise(losses([0.9, 0.5, 0.4])).enough  # 20% better over the last two
    still = advise(losses([0.9, 0.5, 0.4, 0.39, 0.385]))
    assert still.enough and "no closed-loop estimate says it succeeds" in still.reason
    assert enough_at(losses([0.9, 0.5, 0.4, 0.39, 0.385])) == 10.0


def test_a_rule_outside_its_range_and_an_empty_curve_are_refused() -> None:
    for bad in ({"success": 0.0}, {"success": 1.5}, {"stable": 0}, {"plateau": 1.0}):
        with pytest.raises(LabError):
            AdviceRule(**bad)  # type: ignore[arg-type]
    with pytest.raises(LabError, match="no checkpoint yet"):
        advise([])


def _passes(p: float, trials: int = 18, need: int = 17) -> float:
    return sum(math.comb(trials, k) * p**k * (1 - p) ** (trials - k) for k in range(need, trials + 1))


def test_the_rules_operating_characteristic() -> None:
    """How often two independent 18-trial estimates both reach 17/18, by the policy's true success: a policy at
    80% stops the teacher 1 time in 100, at 90% 1 in 5, at 97% 4 in 5 (docs/lab.md lists these)."""
    stop = {p: _passes(p) ** 2 for p in (0.7, 0.8, 0.9, 0.95, 0.97, 1.0)}
    assert stop[0.7] < 0.001 and stop[0.8] < 0.011 and 0.15 < stop[0.9] < 0.25
    assert 0.55 < stop[0.95] < 0.65 and 0.75 < stop[0.97] < 0.85 and stop[1.0] == 1.0
    # ... and the rule computes exactly that: enumerate every pair of outcomes at p = 0.9.
    total = 0.0
    for a in range(19):
        for b in range(19):
            weight = math.comb(18, a) * math.comb(18, b) * 0.9 ** (a + b) * 0.1 ** (36 - a - b)
            total += weight * advise(_curve([a, b])).enough
    assert math.isclose(total, stop[0.9], rel_tol=1e-9)
