"""ACT's temporal ensembling and open-loop chunk execution (`demotape.trainer.chunking`), against values by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from demotape.trainer import OpenLoop, TemporalEnsemble, TrainerError, ensemble_weights, temporal_ensemble


def test_ensemble_weights_are_acts_exponential_oldest_first() -> None:
    w = ensemble_weights(3, m=0.5)
    e = [1.0, math.exp(-0.5), math.exp(-1.0)]  # 1, 0.6065, 0.3679: sum 1.9744
    np.testing.assert_allclose(w, [v / sum(e) for v in e], rtol=1e-12)
    np.testing.assert_allclose(w, [0.50648, 0.30720, 0.18632], atol=1e-5)
    np.testing.assert_allclose(ensemble_weights(4, m=0.0), [0.25] * 4)
    with pytest.raises(TrainerError, match="at least one"):
        ensemble_weights(0)


def test_temporal_ensemble_averages_every_chunk_covering_the_tick() -> None:
    # Chunks of K = 3 predicted at ticks 0, 1, 2 (one action component each).
    chunks = [(0, [[0.0], [1.0], [2.0]]), (1, [[10.0], [11.0], [12.0]]), (2, [[20.0], [21.0], [22.0]])]
    # Tick 2 is covered by all three: they said 2, 11 and 20 of it; m = 0.5 weighs them 0.50648, 0.30720, 0.18632.
    assert temporal_ensemble(chunks, 2, m=0.5)[0] == pytest.approx(0.50648 * 2 + 0.30720 * 11 + 0.18632 * 20, abs=1e-4)
    assert temporal_ensemble(chunks, 2, m=0.0)[0] == pytest.approx(11.0)  # (2 + 11 + 20) / 3
    # Tick 3: the chunk of tick 0 ends at 2; those of 1 and 2 said 12 and 21.
    assert temporal_ensemble(chunks, 3, m=0.0)[0] == pytest.approx(16.5)
    assert temporal_ensemble(chunks, 0)[0] == 0.0
    with pytest.raises(TrainerError, match="no chunk covers tick 5"):
        temporal_ensemble(chunks, 5)


def test_the_ensembling_stepper_asks_every_tick_and_drops_spent_chunks() -> None:
    ens = TemporalEnsemble(m=0.0)
    got = []
    for tick in range(4):
        assert ens.wants(tick)
        ens.add(tick, np.array([[10.0 * tick + j, 1.0] for j in range(2)]))  # K = 2, two components
        got.append(ens.action(tick))
    # Tick 0: 0; tick t > 0: the chunk of t - 1 said 10 (t - 1) + 1, that of t said 10 t: their mean 10 t - 4.5.
    np.testing.assert_allclose([g[0] for g in got], [0.0, 5.5, 15.5, 25.5])
    np.testing.assert_allclose([g[1] for g in got], [1.0] * 4)
    assert len(ens._chunks) == 2  # only those still covering a tick to come


def test_open_loop_executes_the_first_n_actions_then_asks_again() -> None:
    run = OpenLoop(steps=2)
    asked, done = [], []
    for tick in range(5):
        if run.wants(tick):
            asked.append(tick)
            run.add(tick, np.array([[100.0 * tick + j] for j in range(3)]))  # K = 3
        done.append(float(run.action(tick)[0]))
    assert asked == [0, 2, 4]
    assert done == [0.0, 1.0, 200.0, 201.0, 400.0]
    short = OpenLoop(steps=5)
    short.add(0, [[1.0], [2.0]])  # a chunk shorter than n: asked again after its last action
    assert not short.wants(1) and short.wants(2)
    with pytest.raises(TrainerError, match="spent"):
        short.action(2)
    with pytest.raises(TrainerError, match="steps must be >= 1"):
        OpenLoop(0)
