"""`demotape compare A B`: two deploy runs or two studies of one task, on the same trials, told apart.

The trials are paired by key (training seed, shard, pose set, condition, pose, trial index): by construction the
same start and the same noise, so where A succeeds and B does not, the recipe made the difference. The comparison
gives the 2x2 table of paired outcomes, the exact McNemar test on its discordant pairs, the difference in success
(B - A) with a two-stage bootstrap interval over training seeds and trials (lab/_bootstrap.py), and a verdict:
"B is better" or "A is better" where that interval leaves out 0 and McNemar agrees, else "no difference shown"
and about how many more trials (or training seeds) would show one (docs/lab.md, "Comparing two recipes"). Where
a study kept only counts, the same comparison runs on the counts, unpaired, and says so.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from statistics import NormalDist
from typing import Any

import numpy as np

from . import stats
from ._bootstrap import count_replicates, paired_replicates, percentile_interval
from ._compare_read import Cell, CellKey, Outcome, Source, TrialKey, read_source
from .config import CompareConfig
from .errors import LabError

B_BETTER, A_BETTER, NO_DIFFERENCE = "B is better", "A is better", "no difference shown"
UNPAIRED_NOTE = (
    "per-trial outcomes were not kept (a results.json before format 2, without its deploy/ folder), so the trials "
    "cannot be paired: no McNemar test, and the interval takes A's and B's trials as independent, which makes it "
    "wider than a paired one would be"
)


@dataclass(frozen=True)
class Side:
    """One side's trials: successes of trials, mean final offset from the goal in [m] (None: not kept) and mean
    time to goal of its successes in [s]."""

    successes: int
    trials: int
    final_offset_m: float | None
    time_to_goal_s: float | None


@dataclass(frozen=True)
class Pairs:
    """The 2x2 table of paired outcomes."""

    both: int
    only_a: int
    only_b: int
    neither: int


@dataclass(frozen=True)
class Measure:
    """A and B over one selection of trials (all of them, or one shard's).

    Attributes:
        label: "all", or the shard's name.
        a, b: each side's trials.
        pairs: the 2x2 table (None: counts alone, unpaired).
        mcnemar_p: the exact McNemar p-value of the discordant pairs (None: unpaired).
        difference: B's success rate less A's.
        low, high: the difference's bootstrap interval at the comparison's confidence.
        seeds: training seeds in the selection.
        verdict: B_BETTER, A_BETTER or NO_DIFFERENCE.
        more_trials, more_seeds: without a difference shown, about how many more trials (each of A and B), or
            training seeds, would show one of `size_for`; None with a verdict.
        size_for: the difference they are sized for: the observed one, or `detect` where it was 0.
        sentence: the verdict in words, as printed.
    """

    label: str
    a: Side
    b: Side
    pairs: Pairs | None
    mcnemar_p: float | None
    difference: float
    low: float
    high: float
    seeds: int
    verdict: str
    more_trials: int | None
    more_seeds: int | None
    size_for: float | None
    sentence: str


@dataclass(frozen=True)
class Comparison:
    """`compare`'s result: the pooled measure, one per shard where there are several, and notes on what the
    comparison could not do. `to_dict()` is `compare --json`."""

    a: str
    b: str
    task: str
    paired: bool
    confidence: float
    seed: int
    deployments: tuple[str, ...]
    overall: Measure
    shards: tuple[Measure, ...]
    notes: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def compare(config: CompareConfig) -> Comparison:
    """Compares the deploy runs or studies `config.a` and `config.b` on the trials both ran.

    Raises:
        LabError: a side that does not read; different tasks or trial settings; a selection one side lacks; no
            deployment in common; trials or counts that differ between A and B (the first difference named).
    """
    a, b = read_source(config.a), read_source(config.b)
    if config.seeds is not None:
        a, b = _only_seeds(a, "A", config.seeds), _only_seeds(b, "B", config.seeds)
    if config.other_task:
        a, b = _by_minutes(a), _by_minutes(b)
    notes = _same_task(a, b, config.other_task)
    groups = _common_groups(a, b, config)
    paired = a.trials is not None and b.trials is not None
    if paired:
        _same_keys(_within(a.trials, groups), _within(b.trials, groups))  # type: ignore[arg-type]
    else:
        _same_cells(_within(a.cells, groups), _within(b.cells, groups))
        notes.append(UNPAIRED_NOTE)
    shards = sorted({g[0] or "" for g in groups})
    measure = _measure_pairs if paired else _measure_cells
    overall = measure("all", a, b, groups, config)
    if overall.seeds == 1:
        notes.append("one training seed: the interval covers the trials' noise alone, not another seed's policy")
    per_shard = [measure(s, a, b, {g for g in groups if g[0] == s}, config) for s in shards if len(shards) > 1]
    return Comparison(
        str(a.path),
        str(b.path),
        a.task,
        paired,
        config.confidence,
        config.seed,
        tuple(_group_text(g) for g in sorted(groups, key=_group_order)),
        overall,
        tuple(per_shard),
        tuple(notes),
    )


Group = tuple[str | None, str, str | None]  # shard, pose set, condition set


def _group(cell: CellKey) -> Group:
    return cell.shard, cell.poses, cell.conditions


def _group_order(g: Group) -> tuple[str, str, str]:
    return g[0] or "", g[1], g[2] or ""


def _group_text(g: Group) -> str:
    shard, poses, conditions = g
    text = f"{shard + ' ' if shard else ''}{poses} poses"
    return text + (f" under conditions {conditions}" if conditions else "")


def _only_seeds(source: Source, side: str, seeds: tuple[int, ...]) -> Source:
    """`source` with the trials of `seeds` alone; refuses a seed it does not have. The other seeds' trials are
    left out on both sides alike, so what is compared is still the same trials."""
    have = sorted({k.seed for k in source.cells})
    missing = [s for s in seeds if s not in have]
    if missing:
        listed = ", ".join(str(s) for s in have) or "none"
        raise LabError(f"{side} has no training seed {missing[0]}; it has seeds {listed}")
    trials = None if source.trials is None else {k: v for k, v in source.trials.items() if k.cell.seed in seeds}
    cells = {k: v for k, v in source.cells.items() if k.seed in seeds}
    return replace(source, trials=trials, cells=cells)


def _by_minutes(source: Source) -> Source:
    """`source` with each shard named by its demo minutes ("20 min"), so two tasks' shards pair
    (`CompareConfig.other_task`); a deploy run, which has no shard, as it is."""

    def label(shard: str | None) -> str | None:
        return None if shard is None else f"{source.minutes[shard]:g} min"

    def cell(k: CellKey) -> CellKey:
        return k._replace(shard=label(k.shard))

    trials = None if source.trials is None else {k._replace(cell=cell(k.cell)): v for k, v in source.trials.items()}
    minutes = {label(s) or "": m for s, m in source.minutes.items()}
    return replace(source, trials=trials, cells={cell(k): v for k, v in source.cells.items()}, minutes=minutes)


def _same_task(a: Source, b: Source, other_task: bool = False) -> list[str]:
    """Refuses two tasks (unless `other_task`: then noted) or two trial settings; notes a setting one side did
    not record."""
    notes = []
    if a.task != b.task and not other_task:
        raise LabError(
            f"A ran task {a.task} and B task {b.task}: compare two runs of one task (--other-task for two tasks "
            "whose trials are the same, a task and its varied version)"
        )
    if a.task != b.task:
        notes.append(
            f"A ran task {a.task} and B task {b.task} (--other-task): shards paired by demo minutes; the pairing "
            "means the same trials only where both tasks start from the same poses under the same conditions"
        )
    for key in ("trials", "timeout_s", "stall_s"):
        if key in a.settings and key in b.settings and a.settings[key] != b.settings[key]:
            raise LabError(f"A ran {key} {a.settings[key]} and B {key} {b.settings[key]}: not the same trials")
        for side, this, other in (("A", a, b), ("B", b, a)):
            if key not in this.settings and key in other.settings:
                notes.append(f"{side} does not record {key}; {'B' if side == 'A' else 'A'} ran {other.settings[key]}")
    return notes


def _common_groups(a: Source, b: Source, config: CompareConfig) -> set[Group]:
    """The deployments both sides have, of those `config` selects; refuses a selection one side lacks."""
    chosen = []
    for side, source in (("A", a), ("B", b)):
        groups = {_group(k) for k in source.cells}
        kept = {g for g in groups if _selected(g, source, config)}
        if not kept:
            have = ", ".join(sorted(_group_text(g) for g in groups)) or "nothing"
            raise LabError(f"{side} has no {_selection_text(config)}; it has {have}")
        chosen.append(kept)
    common = chosen[0] & chosen[1]
    if not common:
        a_has, b_has = (", ".join(sorted(_group_text(g) for g in c)) for c in chosen)
        raise LabError(f"A and B have no deployment in common: A has {a_has}; B has {b_has}")
    return common


def _selected(g: Group, source: Source, config: CompareConfig) -> bool:
    shard, poses, conditions = g
    if config.shard is not None and shard != config.shard:
        return False
    if config.minutes is not None and source.minutes.get(shard or "") != config.minutes:
        return False
    if config.poses is not None and poses != config.poses:
        return False
    wanted = None if config.conditions == "none" else config.conditions
    return config.conditions is None or conditions == wanted


def _selection_text(config: CompareConfig) -> str:
    parts = [f"shard {config.shard}"] if config.shard else []
    parts += [f"{config.minutes:g}-minute shard"] if config.minutes is not None else []
    parts += [f"{config.poses} poses"] if config.poses else []
    if config.conditions:
        parts.append("trials without conditions" if config.conditions == "none" else f"conditions {config.conditions}")
    return ", ".join(parts) or "trials"


def _within(items: dict[Any, Any], groups: set[Group]) -> dict[Any, Any]:
    return {k: v for k, v in items.items() if _group(k.cell if isinstance(k, TrialKey) else k) in groups}


def _same_keys(a: dict[TrialKey, Outcome], b: dict[TrialKey, Outcome]) -> None:
    """Refuses trials one side ran and the other did not, naming the first."""
    for side, this, other in (("A", a, b), ("B", b, a)):
        missing = next((k for k in this if k not in other), None)
        if missing is not None:
            raise LabError(f"{side} has {missing.text()}; {'B' if side == 'A' else 'A'} does not: not the same trials")


def _same_cells(a: dict[CellKey, Cell], b: dict[CellKey, Cell]) -> None:
    """Refuses deployments one side ran and the other did not, or ran with other numbers of trials."""
    for side, this, other in (("A", a, b), ("B", b, a)):
        missing = next((k for k in this if k not in other), None)
        if missing is not None:
            raise LabError(f"{side} has {missing.text()}; {'B' if side == 'A' else 'A'} does not: not the same trials")
    for key, cell in a.items():
        if cell.trials != b[key].trials:
            raise LabError(f"A has {cell.trials} trials of {key.text()} and B {b[key].trials}: not the same trials")


def _measure_pairs(label: str, a: Source, b: Source, groups: set[Group], config: CompareConfig) -> Measure:
    """A and B trial by trial: the 2x2 table, McNemar, the paired bootstrap."""
    keys = list(_within(a.trials or {}, groups))
    pa, pb = a.trials or {}, b.trials or {}
    seeds = sorted({k.cell.seed for k in keys})
    table = np.zeros((len(seeds), 4), dtype=np.int64)  # per seed: both, only A, only B, neither
    for k in keys:
        table[seeds.index(k.cell.seed), [[3, 2], [1, 0]][pa[k].success][pb[k].success]] += 1
    both, only_a, only_b, neither = (int(x) for x in table.sum(0))
    reps = paired_replicates(table[:, 1], table[:, 2], table.sum(1), config.reps, config.seed)
    n = len(keys)
    sides = [_side([o[k] for k in keys]) for o in (pa, pb)]
    size = _paired_size((only_a + only_b) / n, (only_b - only_a) / n, config)
    return _finish(
        label,
        sides,
        Pairs(both, only_a, only_b, neither),
        stats.mcnemar(only_a, only_b),
        reps,
        len(seeds),
        size,
        config,
    )


def _measure_cells(label: str, a: Source, b: Source, groups: set[Group], config: CompareConfig) -> Measure:
    """A and B from counts alone: the unpaired bootstrap over seeds and each seed's deployments."""
    keys = list(_within(a.cells, groups))
    seeds = sorted({k.seed for k in keys})
    width = max(sum(k.seed == s for k in keys) for s in seeds)
    counts = np.zeros((4, len(seeds), width), dtype=np.int64)  # A's successes, trials, B's; a seed's cells padded
    filled = [0] * len(seeds)
    for k in keys:
        i = seeds.index(k.seed)
        counts[:, i, filled[i]] = (a.cells[k].successes, a.cells[k].trials, b.cells[k].successes, b.cells[k].trials)
        filled[i] += 1
    reps = count_replicates(counts[0], counts[1], counts[2], counts[3], config.reps, config.seed)
    sides = [_cell_side([cells[k] for k in keys]) for cells in (a.cells, b.cells)]
    size = _unpaired_size(sides[0].successes / sides[0].trials, sides[1].successes / sides[1].trials, config)
    return _finish(label, sides, None, None, reps, len(seeds), size, config)


def _side(outcomes: list[Outcome]) -> Side:
    offsets = [o.final_offset_m for o in outcomes if o.final_offset_m is not None]
    times = [o.time_to_goal_s for o in outcomes if o.success and o.time_to_goal_s is not None]
    return Side(sum(o.success for o in outcomes), len(outcomes), _mean(offsets), _mean(times))


def _cell_side(cells: list[Cell]) -> Side:
    timed = [(c.time_to_goal_s, c.successes) for c in cells if c.time_to_goal_s is not None and c.successes]
    weight = sum(w for _, w in timed)
    time = sum(t * w for t, w in timed) / weight if weight else None
    return Side(sum(c.successes for c in cells), sum(c.trials for c in cells), None, time)


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _paired_size(discordant: float, difference: float, config: CompareConfig) -> tuple[int, float]:
    """Paired trials that would show the observed difference (or `detect` where it is 0), and that difference."""
    d = abs(difference) or config.detect
    return stats.paired_trials_needed(discordant, d, config.confidence), d


def _unpaired_size(p_a: float, p_b: float, config: CompareConfig) -> tuple[int, float]:
    """Trials of each side that would show the observed difference (or `detect` around their mean rate)."""
    if p_a == p_b:
        p_b = min(1.0, p_a + config.detect / 2)
        p_a = p_b - config.detect
    return stats.unpaired_trials_needed(p_a, p_b, config.confidence), abs(p_b - p_a)


def _finish(
    label: str,
    sides: list[Side],
    pairs: Pairs | None,
    p: float | None,
    reps: np.ndarray,
    seeds: int,
    size: tuple[int, float],
    config: CompareConfig,
) -> Measure:
    """The measure with its interval, verdict and, without one, the trials and seeds that would show one."""
    a, b = sides
    difference = b.successes / b.trials - a.successes / a.trials
    low, high = (float(x) for x in percentile_interval(reps, config.confidence))
    # Both must say so: the bootstrap carries the seeds' spread, McNemar is exact where few pairs differ (a
    # bootstrap of 4 discordant pairs, all A's, leaves out 0; McNemar's p is 0.125).
    if (low > 0 or high < 0) and (p is None or p <= 1 - config.confidence):
        verdict = B_BETTER if low > 0 else A_BETTER
        sentence = f"{verdict}: {_points(difference)}, {_interval(low, high, config)}"
        return Measure(label, a, b, pairs, p, difference, low, high, seeds, verdict, None, None, None, sentence)
    needed, d = size
    more_trials = max(needed - a.trials, 0)
    per_seed = a.trials / seeds
    if more_trials:
        more_seeds = math.ceil(more_trials / per_seed)
        how = f"about {more_trials} more trials (or {more_seeds} more training seeds)"
    else:  # the trials would do at this difference: the seeds' spread is what hides it
        z = stats.z_score(config.confidence) + NormalDist().inv_cdf(stats.POWER)
        more_seeds = max(1, math.ceil(seeds * ((float(np.std(reps)) * z / d) ** 2 - 1)))
        how = f"about {more_seeds} more training seeds (the seeds differ more than their trials)"
    sentence = f"{NO_DIFFERENCE}; {how} would show a difference of {100 * d:.2g} points"
    return Measure(
        label, a, b, pairs, p, difference, low, high, seeds, NO_DIFFERENCE, more_trials, more_seeds, d, sentence
    )


def _points(difference: float) -> str:
    return f"{100 * difference:+.1f} points"


def _interval(low: float, high: float, config: CompareConfig) -> str:
    return f"{100 * config.confidence:g}% interval {100 * low:+.1f} to {100 * high:+.1f}"
