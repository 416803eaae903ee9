"""The two-stage bootstrap behind `demotape compare`: training seeds resampled, then trials within each.

A study's success varies from training seed to training seed (each seed is a policy of its own) and from trial
to trial within a seed. Resampling only the seeds says nothing with one seed and little with three; resampling
seeds and then trials within each, both with replacement, counts the trials' noise twice (it is in the spread of
the seed means already) and makes the interval too wide when seeds barely differ. So the seed means are
shrunk towards the grand mean by the share of their spread the trials do not explain, and the trials'
deviations are scaled to their unbiased variance (Davison & Hinkley 1997, "Bootstrap methods and their
application", section 3.8): the bootstrap's variance is then the usual unbiased one for two-level data,
whichever level dominates.

Every function takes arrays whose last axis (or last two, for cells) is the seeds, with any leading batch axes,
so the coverage tests run a thousand simulated studies in one call. Differences are B minus A.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def paired_replicates(
    only_a: NDArray[np.integer], only_b: NDArray[np.integer], trials: NDArray[np.integer], reps: int, seed: int
) -> Array:
    """Replicates of the pooled difference in success, B - A, of paired trials.

    Args:
        only_a: per seed (the last axis), the pairs only A succeeded in.
        only_b: per seed, the pairs only B succeeded in.
        trials: per seed, its pairs (>= 1).
        reps: bootstrap replicates.
        seed: seeds the resampling.

    Returns:
        The replicates, shape (*batch, reps).
    """
    rng = np.random.default_rng(seed)
    n = np.asarray(trials, dtype=np.int64)
    p_a, p_b = np.asarray(only_a) / n, np.asarray(only_b) / n
    means = p_b - p_a
    # A pair's difference is -1, 0 or 1; its variance within the seed (unbiased), over the seed's n pairs.
    within = (p_a + p_b - means**2) / np.maximum(n - 1, 1)
    pick, coef = _seeds(means, n, within, reps, rng)
    n_k, pa_k, pb_k = _take(n, pick), _take(p_a, pick), _take(p_b, pick)
    # The picked seed's pairs drawn again: how many only B succeeded in, then only A among the rest.
    b_k = rng.binomial(n_k, pb_k)
    a_k = rng.binomial(n_k - b_k, np.clip(np.divide(pa_k, 1 - pb_k, out=np.zeros_like(pa_k), where=pb_k < 1), 0, 1))
    noise = ((b_k - a_k) / n_k - (pb_k - pa_k)) * np.sqrt(n_k / np.maximum(n_k - 1, 1))
    return _pool(means, n, pick, coef, noise)


def count_replicates(
    a_successes: NDArray[np.integer],
    a_trials: NDArray[np.integer],
    b_successes: NDArray[np.integer],
    b_trials: NDArray[np.integer],
    reps: int,
    seed: int,
) -> Array:
    """Replicates of the pooled difference in success, B - A, from counts alone (no pairs): each seed's cells
    (the last axis: pose sets, conditions; a cell of 0 trials is padding) drawn binomially, A and B apart.

    Args:
        a_successes, a_trials, b_successes, b_trials: shape (*batch, seeds, cells); A and B have as many trials
            in every seed.
        reps: bootstrap replicates.
        seed: seeds the resampling.

    Returns:
        The replicates, shape (*batch, reps).
    """
    rng = np.random.default_rng(seed)
    ka, na, kb, nb = (np.asarray(x, dtype=np.int64) for x in (a_successes, a_trials, b_successes, b_trials))
    n = na.sum(-1)
    # A cell's trials are drawn again from its rate with a share of one success and one failure added to each
    # side (Agresti & Caffo 2000), the share its trials' of the side's: 108/108 is not taken to never fail, which
    # would make 104/108 look surely worse (Fisher's exact p is 0.12).
    share = na / np.maximum(na.sum((-2, -1), keepdims=True), 1)
    pa, pb = (ka + share) / (na + 2 * share), (kb + share) / (nb + 2 * share)
    means = (kb.sum(-1) - ka.sum(-1)) / n
    within = (_cell_var(pa, na) + _cell_var(pb, nb)).sum(-1) / n**2
    pick, coef = _seeds(means, n, within, reps, rng)
    drawn_b = _cell_noise(rng, _take_cells(pb, pick), _take_cells(nb, pick))
    noise = (drawn_b - _cell_noise(rng, _take_cells(pa, pick), _take_cells(na, pick))) / _take(n, pick)
    return _pool(means, n, pick, coef, noise)


def percentile_interval(replicates: Array, confidence: float) -> tuple[Array, Array]:
    """The equal-tailed percentile interval of `replicates` (the last axis) at `confidence`."""
    tail = 100 * (1 - confidence) / 2
    lo, hi = np.percentile(replicates, [tail, 100 - tail], axis=-1)
    return lo, hi


def _seeds(
    means: Array, n: NDArray[np.integer], within: Array, reps: int, rng: np.random.Generator
) -> tuple[NDArray[np.integer], Array]:
    """The seeds each replicate draws, shape (*batch, reps, seeds), and how far their means are kept from the
    grand mean: the share of the seed means' spread beyond what their trials' noise explains, scaled so the
    resampled mean's variance is that share's unbiased estimate (0 with one seed, or seeds that differ no more
    than their trials do)."""
    seeds = means.shape[-1]
    pick = rng.integers(0, seeds, size=(*means.shape[:-1], reps, seeds))
    if seeds < 2:
        return pick, np.zeros(means.shape[:-1])
    w = n / n.sum(-1, keepdims=True)
    grand = (w * means).sum(-1, keepdims=True)
    spread = (w * (means - grand) ** 2).sum(-1) * seeds / (seeds - 1)
    beyond = np.maximum(spread - (w * within).sum(-1), 0.0)
    share = np.divide(beyond, spread, out=np.zeros_like(spread), where=spread > 0)
    return pick, np.sqrt(share * seeds / (seeds - 1))


def _pool(means: Array, n: NDArray[np.integer], pick: NDArray[np.integer], coef: Array, noise: Array) -> Array:
    """Each replicate's pooled difference: the picked seeds' shrunk means plus their trials' noise, weighted by
    their trials."""
    grand = (n * means).sum(-1) / n.sum(-1)
    n_k = _take(n, pick)
    shrunk = grand[..., None, None] + coef[..., None, None] * (_take(means, pick) - grand[..., None, None])
    return ((shrunk + noise) * n_k).sum(-1) / n_k.sum(-1)


def _take(values: NDArray, pick: NDArray[np.integer]) -> NDArray:
    """Per seed values (*batch, seeds) at the picked seeds (*batch, reps, seeds)."""
    return np.take_along_axis(np.asarray(values)[..., None, :], pick, axis=-1)


def _take_cells(values: NDArray, pick: NDArray[np.integer]) -> NDArray:
    """Per cell values (*batch, seeds, cells) at the picked seeds: (*batch, reps, seeds, cells)."""
    return np.take_along_axis(np.asarray(values)[..., None, :, :], pick[..., None], axis=-2)


def _cell_var(p: Array, n: NDArray[np.integer]) -> Array:
    """The variance of a cell's success count, unbiased: n p (1 - p) n / (n - 1)."""
    return n * p * (1 - p) * n / np.maximum(n - 1, 1)


def _cell_noise(rng: np.random.Generator, p: Array, n: NDArray[np.integer]) -> Array:
    """Each cell's success count drawn again, less its mean, scaled to the unbiased variance; summed over cells."""
    draws = rng.binomial(n, p) - n * p
    return (draws * np.sqrt(n / np.maximum(n - 1, 1))).sum(-1)
