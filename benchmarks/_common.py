"""Shared helpers of the benchmark scripts: timing medians and a 20-minute session to work on."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path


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


def bare_mcap_iteration(paths: list[Path]) -> int:
    """The baseline the reading benchmarks compare with: every message read by the mcap library, none decoded."""
    from mcap.reader import make_reader

    n = 0
    for path in paths:
        with open(path, "rb") as f:
            for _ in make_reader(f).iter_messages():
                n += 1
    return n
