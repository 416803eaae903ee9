"""lab/stats.py against known answers: Wilson intervals as published, and rates that never print as 100% unless
they are."""

from __future__ import annotations

import math

import pytest

from demotape.lab.stats import (
    interval_text,
    mcnemar,
    paired_trials_needed,
    percent,
    rate,
    unpaired_trials_needed,
    wilson,
    z_score,
)


@pytest.mark.parametrize(
    ("successes", "trials", "low", "high"),
    # Newcombe (1998), "Two-sided confidence intervals for the single proportion", Table II, the score method
    # without continuity correction (95%).
    [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)],
)
def test_wilson_matches_newcombes_published_intervals(successes: int, trials: int, low: float, high: float) -> None:
    lo, hi = wilson(successes, trials)
    assert (round(lo, 4), round(hi, 4)) == (low, high)


def test_wilson_at_other_levels_and_its_symmetry() -> None:
    assert math.isclose(z_score(), 1.959964, abs_tol=1e-6) and math.isclose(z_score(0.90), 1.644854, abs_tol=1e-6)
    lo, hi = wilson(17, 18, confidence=0.90)
    assert (round(lo, 3), round(hi, 3)) == (0.785, 0.988)  # by hand: centre 0.8864, half 0.1012 (z = 1.645)
    assert wilson(0, 0) == (0.0, 1.0)
    for k in range(19):
        lo, hi = wilson(k, 18)
        assert 0.0 <= lo <= k / 18 <= hi <= 1.0
        assert math.isclose(lo, 1 - wilson(18 - k, 18)[1], abs_tol=1e-12)
    assert wilson(18, 18)[1] == 1.0 and wilson(0, 18)[0] == 0.0
    assert wilson(34, 36)[1] - wilson(34, 36)[0] < wilson(17, 18)[1] - wilson(17, 18)[0]
    with pytest.raises(ValueError, match="between 0 and trials"):
        wilson(19, 18)
    with pytest.raises(ValueError, match="confidence"):
        wilson(1, 2, confidence=95)


def test_a_rate_that_is_not_all_or_nothing_never_prints_as_either() -> None:
    assert percent(215, 216) == "99.5%" and percent(1, 1000) == "0.1%"
    assert percent(17, 18) == "94%" and percent(18, 18) == "100%" and percent(0, 5) == "0%" and percent(0, 0) == "-"
    for n in (18, 54, 216, 432, 5000):
        for k in (1, n - 1):
            assert percent(k, n) not in ("0%", "100%")
            lo, hi = interval_text(k, n).rstrip("%").split("-")
            assert float(hi) < 100 if k < n else True
            assert float(lo) > 0


def test_the_printed_rate_is_the_count_and_its_interval() -> None:
    assert rate(17, 18) == "17/18 (95% 74-99%)"
    assert rate(18, 18) == "18/18 (95% 82-100%)"
    assert rate(0, 18) == "0/18 (95% 0-18%)"
    assert rate(215, 216) == "215/216 (95% 97-99.9%)"
    assert rate(17, 18, confidence=0.90) == "17/18 (90% 79-99%)"


@pytest.mark.parametrize(
    ("only_a", "only_b", "p"),
    # By hand: twice the binomial(n, 1/2) tail at the smaller count. b=1, c=7: 2 * (1 + 8) / 256.
    [
        (1, 7, 2 * (1 + 8) / 256),
        (7, 1, 2 * (1 + 8) / 256),
        (0, 5, 2 / 32),
        (3, 3, 1.0),
        (0, 0, 1.0),
        (2, 10, 2 * 79 / 4096),
    ],
)
def test_mcnemar_is_the_exact_binomial_tail_of_the_discordant_pairs(only_a: int, only_b: int, p: float) -> None:
    assert math.isclose(mcnemar(only_a, only_b), p, rel_tol=1e-12)


def test_trials_needed_grow_as_the_difference_shrinks_and_match_the_textbook() -> None:
    # Fleiss 4.14 without correction, p1 0.6, p2 0.8 at 95%/80%: (1.96 sqrt(0.42) + 0.8416 sqrt(0.4))^2 / 0.04.
    assert unpaired_trials_needed(0.6, 0.8) == math.ceil(
        (1.959964 * math.sqrt(0.42) + 0.841621 * math.sqrt(0.4)) ** 2 / 0.04
    )
    # Connor's paired size with psi 0.2, d 0.1: (1.96 sqrt(0.2) + 0.8416 sqrt(0.19))^2 / 0.01 -> 155.
    assert paired_trials_needed(0.2, 0.1) == 155
    assert paired_trials_needed(0.2, 0.05) > paired_trials_needed(0.2, 0.1)
    assert paired_trials_needed(0.0, 0.05) == paired_trials_needed(0.05, 0.05)  # psi is at least |d|
    assert unpaired_trials_needed(0.9, 0.95) > unpaired_trials_needed(0.6, 0.8)
    with pytest.raises(ValueError, match="not be 0"):
        paired_trials_needed(0.1, 0.0)
