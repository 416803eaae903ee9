"""Success rates and their intervals, in one place: every report, `demotape compare` and the advisor use these.

A success rate is printed with its Wilson score interval at 95% unless a caller asks for another level
(`CONFIDENCE`): 18 trials say little more than "between 74% and 99%", and the interval says so. A rate that is not
all or nothing never prints as 100% or 0%: 215/216 is 99.5%, not 100%.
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
