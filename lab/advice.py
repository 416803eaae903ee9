"""When a teacher may stop recording: the advisor's rule over a learner's checkpoints (docs/lab.md, "Learning
while recording").

A checkpoint is the policy trained on the first M demo minutes, with its estimate: the validation loss on the
shard's held-back demos and, in the sim, the closed-loop success on the task's pose set. The rule:

- **with a success estimate** (the sim): "enough" at the first checkpoint where the last `stable` checkpoints
  each succeeded in at least `success` of their trials (17 of 18 by default), for `stable` = 2 checkpoints in a
  row: one lucky estimate does not stop a teacher, and the second confirms the first on more data;
- **without one** (a real arm, or `--no-estimate`): the offline curve alone; "enough" where the validation loss
  has improved by less than `plateau` (relative) over the last `stable` checkpoints. That says the policy stopped
  learning from the new demos, not that it succeeds: the advice says so.

Every estimate's success carries its 95% Wilson interval (lab/stats.py), as 18 trials say little more than that.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

from .errors import LabError
from .stats import rate


@dataclass(frozen=True)
class AdviceRule:
    """The advisor's rule (see the module's docstring).

    Attributes:
        success: the share of a checkpoint's trials that must succeed for it to count as good.
        stable: how many good checkpoints in a row say "enough" (and, without a success estimate, over how many
            checkpoints the validation loss must have stopped improving).
        plateau: without a success estimate: the largest relative improvement of the validation loss over the
            last `stable` checkpoints that still counts as stopped.
    """

    success: float = 17 / 18
    stable: int = 2
    plateau: float = 0.05

    def __post_init__(self) -> None:
        if not 0 < self.success <= 1:
            raise LabError(f"AdviceRule.success must be in (0, 1], got {self.success}")
        if self.stable < 1:
            raise LabError(f"AdviceRule.stable must be >= 1, got {self.stable}")
        if not 0 <= self.plateau < 1:
            raise LabError(f"AdviceRule.plateau must be in [0, 1), got {self.plateau}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values."""
        return asdict(self)


class Estimate(NamedTuple):
    """What a checkpoint's policy is worth, as far as the learner measured it.

    Attributes:
        minutes: the demo minutes it was trained on.
        val_loss: its validation loss on the shard's held-back demos (None: the shard has none).
        successes: closed-loop successes (None: not evaluated).
        trials: closed-loop trials run.
    """

    minutes: float
    val_loss: float | None
    successes: int | None = None
    trials: int = 0


class Advice(NamedTuple):
    """The advisor's word at one checkpoint."""

    enough: bool
    reason: str

    @property
    def word(self) -> str:
        return "enough" if self.enough else "keep going"


def _rate(e: Estimate) -> str:
    assert e.successes is not None
    return rate(e.successes, e.trials)


def _good(e: Estimate, rule: AdviceRule) -> bool:
    return e.successes is not None and e.trials > 0 and e.successes >= rule.success * e.trials - 1e-9


def _needed(rule: AdviceRule, trials: int) -> str:
    return f"{math.ceil(rule.success * trials - 1e-9)}/{trials}"


def advise(curve: list[Estimate], rule: AdviceRule | None = None) -> Advice:
    """The advice after the last checkpoint of `curve` (in demo-minute order), with its reason in one line.

    Raises:
        LabError: an empty curve.
    """
    rule = rule or AdviceRule()
    if not curve:
        raise LabError("no checkpoint yet: nothing to advise on")
    last = curve[-1]
    if last.successes is not None:
        return _by_success(curve, rule)
    return _by_loss(curve, rule)


def _by_success(curve: list[Estimate], rule: AdviceRule) -> Advice:
    last = curve[-1]
    tail = curve[-rule.stable :]
    need = _needed(rule, last.trials)
    if len(tail) == rule.stable and all(_good(e, rule) for e in tail):
        first = curve[-rule.stable - 1] if len(curve) > rule.stable else tail[0]
        span = last.minutes - first.minutes
        trend = f"success {first.successes}/{first.trials} -> {last.successes}/{last.trials} over the last {span:g} min"
        return Advice(True, f"{trend}; >= {need} for {rule.stable} checkpoints in a row: enough")
    good = 0
    for e in reversed(curve):
        if not _good(e, rule):
            break
        good += 1
    since = f"; {good} of {rule.stable} in a row so far" if good else ""
    return Advice(
        False,
        f"success {_rate(last)} at {last.minutes:g} min; needs >= {need} for {rule.stable} checkpoints in a row"
        f"{since}: keep going",
    )


def _by_loss(curve: list[Estimate], rule: AdviceRule) -> Advice:
    last = curve[-1]
    losses = [e.val_loss for e in curve]
    if last.val_loss is None or len(curve) <= rule.stable or any(v is None for v in losses[-rule.stable - 1 :]):
        return Advice(
            False, f"no closed-loop estimate, and too short a validation curve at {last.minutes:g} min: keep going"
        )
    before = curve[-rule.stable - 1]
    assert before.val_loss is not None
    best_before = min(v for v in losses[: -rule.stable] if v is not None)
    gain = (
        (best_before - min(v for v in losses[-rule.stable :] if v is not None)) / best_before
        if best_before > 0
        else 0.0
    )
    span = last.minutes - before.minutes
    trend = (
        f"validation loss {before.val_loss:.3g} -> {last.val_loss:.3g} over the last {span:g} min "
        f"({100 * gain:+.0f}% best to best)"
    )
    if gain < rule.plateau:
        return Advice(
            True,
            f"{trend}, under {100 * rule.plateau:g}%: enough by the offline curve (it stopped improving; no "
            "closed-loop estimate says it succeeds)",
        )
    return Advice(False, f"{trend}: still learning from new demos: keep going")


def enough_at(curve: list[Estimate], rule: AdviceRule | None = None) -> float | None:
    """The demo minutes of the first checkpoint at which the advice is "enough" (None: never)."""
    for k in range(1, len(curve) + 1):
        if advise(curve[:k], rule).enough:
            return curve[k - 1].minutes
    return None
