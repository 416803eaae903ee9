"""Success rates and their intervals, in one place: every report, `demotape compare` and the advisor use these.

A success rate is printed with its Wilson score interval at 95% unless a caller asks for another level
(`CONFIDENCE`): 18 trials say little more than "between 74% and 99%", and the interval says so. A rate that is not
all or nothing never prints as 100% or 0%: 215/216 is 99.5%, not 100%. Two recipes on the same trials are told
apart by the exact McNemar test, and the trials that would tell them apart are sized here too.
"""

from __future__ import annotations

import math
from statistics import NormalDist

CONFIDENCE = 0.95
"""The level of every interval demotape prints or writes unless told otherwise."""


def z_score(confidence: float = CONFIDENCE) -> float:
    """The two-sided standard normal quantile of `confidence` (0.95: 1.95996...)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be between 0 and 1 (exclusive), not {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2)


def wilson(successes: int, trials: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of `successes` in `trials` at `confidence`; (0, 1) without trials."""
    if trials <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be between 0 and trials ({trials}), not {successes}")
    z = z_score(confidence)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    # The bounds are exact at the ends (0/n has lower bound 0, n/n upper bound 1); rounding must not move them.
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def percent(successes: int, trials: int) -> str:
    """`successes / trials` as a percentage with as many decimals as it takes for a rate that is not all or
    nothing to print as neither 100% nor 0% (215/216: "99.5%", 17/18: "94%"); "-" without trials."""
    if trials <= 0:
        return "-"
    return share_percent(successes / trials)


def share_percent(share: float) -> str:
    """A share in [0, 1] as `percent` prints it, where only the share is known (a seed's rate in results)."""
    return f"{_whole(100 * share, exact=share in (0.0, 1.0))}%"


def interval_text(successes: int, trials: int, confidence: float = CONFIDENCE) -> str:
    """The interval alone, for a table cell: "74-99%"; "-" without trials. A bound that is not exactly 0 or 1
    (a lower one above 0 successes, an upper one below all) is never printed as 0 or 100."""
    if trials <= 0:
        return "-"
    lo, hi = wilson(successes, trials, confidence)
    return f"{_whole(100 * lo, exact=successes == 0)}-{_whole(100 * hi, exact=successes == trials)}%"


def rate(successes: int, trials: int, confidence: float = CONFIDENCE) -> str:
    """ "17/18 (95% 74-99%)": the count with its interval, what every printed rate looks like."""
    if trials <= 0:
        return "0/0"
    return f"{successes}/{trials} ({confidence * 100:g}% {interval_text(successes, trials, confidence)})"


def _whole(value: float, exact: bool) -> str:
    """`value` (a percentage) in whole numbers, or with the fewest decimals that keep a value strictly inside
    (0, 100) from printing as either end unless it is `exact`ly an end."""
    for decimals in range(0, 6):
        text = f"{value:.{decimals}f}"
        if exact or float(text) not in (0.0, 100.0):
            return text
    return f"{value:g}"


def interval_field(successes: int, trials: int) -> list[float]:
    """The interval as report.json and results.json write it, under `interval_95`: [low, high], 4 decimals."""
    return [round(bound, 4) for bound in wilson(successes, trials)]


POWER = 0.8
"""The power `trials_needed` sizes a study for: 4 in 5 studies of that size would show the difference."""


def mcnemar(only_a: int, only_b: int) -> float:
    """The exact two-sided McNemar p-value of paired outcomes: under no difference, each of the `only_a + only_b`
    discordant pairs is A's or B's with probability 1/2, so the smaller count is binomial(only_a + only_b, 1/2);
    p is twice its tail, at most 1 (1 without discordant pairs)."""
    if only_a < 0 or only_b < 0:
        raise ValueError(f"discordant counts must be >= 0, not {only_a} and {only_b}")
    n = only_a + only_b
    tail = sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1)) / 2**n
    return min(1.0, 2 * tail)


def paired_trials_needed(discordant: float, difference: float, confidence: float = CONFIDENCE) -> int:
    """Paired trials that would show `difference` (B - A) at `confidence` with power POWER, by the normal
    approximation for paired proportions (Connor 1987): n = (z_a sqrt(psi) + z_b sqrt(psi - d^2))^2 / d^2,
    psi the share of discordant pairs (taken as at least |d|: fewer discordant pairs cannot make d)."""
    d = abs(difference)
    if d <= 0:
        raise ValueError("the difference to detect must not be 0")
    psi = min(1.0, max(discordant, d))
    z_a, z_b = z_score(confidence), NormalDist().inv_cdf(POWER)
    return math.ceil((z_a * math.sqrt(psi) + z_b * math.sqrt(max(psi - d * d, 0.0))) ** 2 / (d * d))


def unpaired_trials_needed(p_a: float, p_b: float, confidence: float = CONFIDENCE) -> int:
    """Trials of each of A and B that would show the difference between success rates `p_a` and `p_b` at
    `confidence` with power POWER, unpaired (the two-proportion normal approximation; Fleiss, "Statistical
    methods for rates and proportions", 3rd ed., eq. 4.14 without continuity correction)."""
    d = abs(p_b - p_a)
    if d <= 0:
        raise ValueError("the difference to detect must not be 0")
    mean = (p_a + p_b) / 2
    z_a, z_b = z_score(confidence), NormalDist().inv_cdf(POWER)
    spread = z_a * math.sqrt(2 * mean * (1 - mean)) + z_b * math.sqrt(p_a * (1 - p_a) + p_b * (1 - p_b))
    return math.ceil(spread**2 / (d * d))
