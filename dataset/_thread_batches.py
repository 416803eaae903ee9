"""Batches of a `ShardDataset` decoded by a pool of threads in the consumer's process (`make_loader`'s
`backend="thread"`)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt


class Rows(Protocol):
    """What the threads need of a `ShardDataset` (loader.py): its length, each batch's views, images and targets."""

    epoch: int

    def __len__(self) -> int: ...

    def batch_shape(self, n: int) -> tuple[int, ...]: ...

    def views(self, indices: npt.NDArray[np.int64]) -> Any: ...

    def decode_rows(
        self, indices: npt.NDArray[np.int64], out: npt.NDArray[np.uint8], views: Any, ks: Iterable[int]
    ) -> None: ...

    def targets(
        self, indices: npt.NDArray[np.int64], quarter_turns: Any, flips: Any = None
    ) -> npt.NDArray[np.float32]: ...

    def inputs(self, images: Any, indices: npt.NDArray[np.int64], views: Any) -> Any: ...

    def channels_first(self, images: Any) -> Any: ...


class ThreadBatches:
    """Batches decoded by a pool of threads in this process (OpenCV's decode releases the GIL).

    No pickling, shared memory or process start-up: on a 2-core machine this matches a bare decode loop,
    where worker processes lose about a third to handing batches across processes.
    """

    def __init__(
        self,
        dataset: Rows,
        batch_size: int,
        shuffle: bool,
        threads: int,
        seed: int,
        drop_last: bool,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.dataset = dataset
        self.batch_size = batch_size
        self.shuffle = shuffle
        self.drop_last = drop_last
        self.seed, self.epoch = seed, 0
        self.rank, self.world_size = rank, world_size
        self._pool = ThreadPoolExecutor(max(1, threads), thread_name_prefix="demotape-decode")
        # Batches are assembled on their own thread: a decode thread waiting on its own pool would starve it.
        self._assembler = ThreadPoolExecutor(1, thread_name_prefix="demotape-batch")
        self._threads = max(1, threads)

    def _rows(self) -> int:
        return len(self.dataset) // self.world_size if self.world_size > 1 else len(self.dataset)

    def __len__(self) -> int:
        n, b = self._rows(), self.batch_size
        return n // b if self.drop_last else -(-n // b)

    def _batch(self, indices: npt.NDArray[np.int64]) -> Any:
        import torch

        out = np.empty(self.dataset.batch_shape(len(indices)), dtype=np.uint8)
        parts = np.array_split(np.arange(len(indices)), self._threads)
        views = self.dataset.views(indices)
        list(self._pool.map(lambda part: self.dataset.decode_rows(indices, out, views, part), parts))
        targets = torch.from_numpy(self.dataset.targets(indices, views.turns, views.flips))
        return self.dataset.inputs(self.dataset.channels_first(torch.from_numpy(out)), indices, views), targets

    def __iter__(self) -> Iterator[tuple[Any, Any]]:
        from concurrent.futures import Future

        n = len(self.dataset)
        order = np.random.default_rng([self.seed, self.epoch]).permutation(n) if self.shuffle else np.arange(n)
        # Each rank takes every world_size-th row, all ranks the same count (DDP steps in lockstep).
        order = order[self.rank :: self.world_size][: self._rows()]
        stops = range(0, len(order) - (self.batch_size - 1 if self.drop_last else 0), self.batch_size)
        batches = [order[a : a + self.batch_size] for a in stops]
        ahead: Future[Any] | None = None
        for k in range(len(batches)):
            # One batch decodes in the background while the consumer works on the previous one.
            current = ahead.result() if ahead is not None else self._batch(batches[k])
            ahead = self._assembler.submit(self._batch, batches[k + 1]) if k + 1 < len(batches) else None
            yield current
