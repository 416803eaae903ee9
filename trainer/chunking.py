"""Turning a chunk policy's chunks into one action per tick, the two ways ACT measured (Zhao et al., "Learning
Fine-Grained Bimanual Manipulation with Low-Cost Hardware", 2023): execute each chunk's first n actions open-loop
and then ask again (`OpenLoop`), or ask every tick and average what every chunk still covering this tick said of
it, older ones weighted more (`TemporalEnsemble`, `temporal_ensemble`). Pure: ticks are integers (a control
loop's), chunks K x A arrays (`ChunkPolicy.act`), nothing here knows a robot or a clock.

Both answer the same calls, so a control loop takes either: `wants(tick)` (run the policy this tick?),
`add(tick, chunk)` (the chunk it gave, its first action for `tick`), `action(tick)`, and `reset()` (a new trial:
its tick 0 owes nothing to the last trial's chunks).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from .errors import TrainerError

F64 = npt.NDArray[np.float64]
ACT_M = 0.01  # ACT's ensembling rate: weights exp(-m i), i = 0 the oldest chunk's


def ensemble_weights(count: int, m: float = ACT_M) -> F64:
    """ACT's weights of `count` predictions of one tick's action, oldest first: exp(-m i) for i = 0 .. count - 1,
    normalised to sum 1. m > 0 favours the older chunks (ACT's choice: slower to change, smoother), m = 0 is the
    plain mean, m < 0 favours the newer ones."""
    if count < 1:
        raise TrainerError(f"ensemble_weights needs at least one prediction, got {count}")
    w = np.exp(-m * np.arange(count, dtype=np.float64))
    return w / w.sum()


def temporal_ensemble(chunks: Sequence[tuple[int, npt.ArrayLike]], tick: int, m: float = ACT_M) -> F64:
    """The action for `tick` from every chunk that covers it: the `ensemble_weights` mean of what each said of it.

    Args:
        chunks: (the tick a chunk was predicted at, its K x A actions: row 0 for that tick, row j for j ticks on).
        tick: the tick to act on.
        m: the ensembling rate (`ensemble_weights`).

    Raises:
        TrainerError: no chunk covers `tick`.
    """
    covering = sorted(((start, np.asarray(c, dtype=np.float64)) for start, c in chunks), key=lambda sc: sc[0])
    said = [c[tick - start] for start, c in covering if start <= tick < start + len(c)]
    if not said:
        raise TrainerError(f"no chunk covers tick {tick}")
    return ensemble_weights(len(said), m) @ np.stack(said)


class TemporalEnsemble:
    """ACT's temporal ensembling as a control loop runs it: the policy every tick, each tick's action the
    `temporal_ensemble` of the chunks still covering it (at most K of them; older ones are dropped).

    Args:
        m: the ensembling rate (`ensemble_weights`; ACT's 0.01).
    """

    def __init__(self, m: float = ACT_M) -> None:
        self.m = m
        self._chunks: list[tuple[int, F64]] = []

    def reset(self) -> None:
        """Forgets every chunk (a new trial)."""
        self._chunks = []

    def wants(self, tick: int) -> bool:
        """Always: every tick adds a chunk."""
        del tick
        return True

    def add(self, tick: int, chunk: npt.ArrayLike) -> None:
        """The chunk the policy gave at `tick` (K x A, row 0 for `tick`)."""
        self._chunks = [(s, c) for s, c in self._chunks if s + len(c) > tick] + [(tick, np.asarray(chunk, float))]

    def action(self, tick: int) -> F64:
        """The action for `tick`.

        Raises:
            TrainerError: no chunk added covers it.
        """
        return temporal_ensemble(self._chunks, tick, self.m)


class OpenLoop:
    """Each chunk's first `steps` actions executed open-loop, then the policy asked again (or sooner, where a
    chunk is shorter).

    Args:
        steps: n, the actions of a chunk executed before the next is asked for (1: the policy every tick, only
            its first action used).
    """

    def __init__(self, steps: int) -> None:
        if steps < 1:
            raise TrainerError(f"OpenLoop.steps must be >= 1, got {steps}")
        self.steps = steps
        self._chunk: tuple[int, F64] | None = None

    def reset(self) -> None:
        """Forgets the chunk (a new trial)."""
        self._chunk = None

    def wants(self, tick: int) -> bool:
        """Whether the policy must run at `tick`: no chunk yet, or this chunk's n actions (or all it has) are spent."""
        if self._chunk is None:
            return True
        start, chunk = self._chunk
        return not start <= tick < start + min(self.steps, len(chunk))

    def add(self, tick: int, chunk: npt.ArrayLike) -> None:
        """The chunk the policy gave at `tick` (K x A, row 0 for `tick`): it replaces the one before."""
        self._chunk = (tick, np.asarray(chunk, dtype=np.float64))

    def action(self, tick: int) -> F64:
        """The action for `tick`: row `tick - start` of the current chunk.

        Raises:
            TrainerError: no chunk, or `tick` past its n actions (`wants` said to run the policy).
        """
        if self._chunk is None or self.wants(tick):
            raise TrainerError(f"tick {tick}: the chunk's open-loop actions are spent; add the policy's next chunk")
        start, chunk = self._chunk
        return chunk[tick - start]
