"""Shared helpers of the benchmark scripts: timing medians, a 20-minute session, a shard of about N images."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from demotape.dataset.slicer import ShardSummary


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time [s] of `repeats` calls of fn."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def sessions(inputs: list[Path] | None, out: Path, minutes: float = 20.0) -> list[Path]:
    """The given session files, or a fresh `minutes`-long recording in `out`."""
    if inputs:
        return inputs
    from demotape.recorder import RecordConfig, record_session

    print(f"recording a {minutes:g}-minute session to benchmark on (about {minutes * 6:.0f} s)...", flush=True)
    return [record_session(RecordConfig(out_dir=out, minutes=minutes)).path]


def shard_of_about(
    paths: list[Path], out: Path, images: int, val_fraction: float | None = None
) -> tuple[ShardSummary, float]:
    """A 20-minute shard of `paths` in `out`/shard with about `images` images, and the fps it was sliced at:
    a probe slice at the sessions' 30 Hz says how many there are, and the fps scales that down (or up)."""
    from demotape.dataset import SliceConfig, slice_sessions

    (probe,) = slice_sessions(SliceConfig(tuple(paths), out / "probe", (20.0,)), warn=lambda line: None)
    fps = 30.0 * images / probe.images
    extra = {} if val_fraction is None else {"val_fraction": val_fraction}
    config = SliceConfig(tuple(paths), out / "shard", (20.0,), fps=fps, **extra)
    (shard,) = slice_sessions(config, warn=lambda line: None)
    return shard, fps


def bare_mcap_iteration(paths: list[Path]) -> int:
    """The baseline the reading benchmarks compare with: every message read by the mcap library, none decoded."""
    from mcap.reader import make_reader

    n = 0
    for path in paths:
        with open(path, "rb") as f:
            for _ in make_reader(f).iter_messages():
                n += 1
    return n
