"""Deployment trials in worker processes: each loads the policy once and runs whole trials.

Trials are independent and seeded per (seed, pose, trial), so the order they run in changes nothing. Each
worker gets an equal share of the cores for torch and ONNX Runtime (they would oversubscribe otherwise),
and is started with "spawn": MuJoCo's EGL context does not survive a fork.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .deploy import DeployConfig, TrialResult

_POLICY: Any = None


def threads_per_worker(workers: int) -> int:
    """Cores for each of `workers` processes' inference threads (at least 1)."""
    return max(1, (os.cpu_count() or 1) // workers)


def _start_worker(config: DeployConfig, threads: int) -> None:
    global _POLICY
    import torch

    from demotape.trainer import Policy

    torch.set_num_threads(threads)  # ONNX Runtime's session takes torch's count too (trainer/policy.py)
    _POLICY = Policy.load(config.policy, runtime=config.runtime)


def _trial(config: DeployConfig, pose: dict[str, Any], trial: int) -> TrialResult:
    from .deploy import run_trial

    return run_trial(config, _POLICY, pose, trial)


def run_trials(
    config: DeployConfig, work: list[tuple[dict[str, Any], int]], done: Callable[[int], None]
) -> Iterator[TrialResult]:
    """Runs every (pose, trial) of `work` on `config.workers` processes; yields results as they finish and
    calls done(count) after each."""
    context = multiprocessing.get_context("spawn")
    threads = threads_per_worker(config.workers)
    with ProcessPoolExecutor(config.workers, context, _start_worker, (config, threads)) as pool:
        futures = [pool.submit(_trial, config, pose, trial) for pose, trial in work]
        for count, future in enumerate(as_completed(futures), start=1):
            yield future.result()
            done(count)
