"""The task model of a study (or one deployment): tasks, their inputs, where they run, what failed.

A task is a module-level function with plain arguments; an argument `Need(key)` is the result of the task of
that key, which therefore runs first. `run.run_tasks` runs a list of them in this process, on a process
pool (`_pool.py`) or on Ray (`_ray.py`); this module is what all three share.
"""

from __future__ import annotations

import importlib.util
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from ..errors import LabError

EXECUTORS = ("local", "ray")
RETRIES = 1  # a task that fails is run once more, then reported
RAY_MISSING = "the ray executor needs Ray: pip install 'demotape[ray]'"


@dataclass(frozen=True)
class Need:
    """An argument of a task: the result of the task `key` (which runs first)."""

    key: str


@dataclass(frozen=True)
class Job:
    """One unit of work.

    Attributes:
        key: unique in its graph ("train/cup-4/seed-0", "trial/cup-4/seed-0/default/close-1/0").
        fn: a module-level function (it travels to a worker by reference), called as fn(*args, say=say).
        args: plain values, or Need(key) for the result of an earlier task.
        stage: the stages.json entry its wall time counts toward (a deployment's is the sum of its trials').
        cpus: cores it asks for (a training: its torch threads; a trial: 1).
        gpus: GPUs it asks for (Ray only).
        threads: torch / ONNX Runtime intra-op threads while it runs on a worker (None: leave them).
        after: keys of tasks it runs after without taking their results (a training after the slicing).
        note: said when it starts (on Ray: when it is queued).
    """

    key: str
    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    stage: str | None = None
    cpus: int = 1
    gpus: float = 0.0
    threads: int | None = None
    after: tuple[str, ...] = ()
    note: str | None = None

    def needs(self) -> list[str]:
        """The keys of the tasks this one waits for."""
        return [a.key for a in self.args if isinstance(a, Need)] + list(self.after)


class Failed(NamedTuple):
    """A task that failed twice, or did not run because a task it needs failed."""

    key: str
    error: str


@dataclass(frozen=True)
class ExecutorConfig:
    """Where a study's tasks run.

    Attributes:
        kind: "local" (this machine) or "ray".
        address: a Ray cluster to join ("auto", "HOST:6379", "ray://HOST:10001"); None starts a Ray instance
            on this machine (ray only).
        workers: local: processes running tasks at once (1: everything in this process, as before);
            ray: the cores of the Ray instance started here (None: all of them; not with an address).
        train_cpus: cores a training task asks for, and its torch threads (None: this process's torch thread
            count, what a local run trains with: the same threads give the same losses).
        train_gpus: GPUs a training task asks for (Ray; 0: trains on CPU).
    """

    kind: str = "local"
    address: str | None = None
    workers: int | None = None
    train_cpus: int | None = None
    train_gpus: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise LabError(f"unknown executor {self.kind!r}; choose from {', '.join(EXECUTORS)}")
        if self.workers is not None and self.workers < 1:
            raise LabError(f"ExecutorConfig.workers must be >= 1, got {self.workers}")
        if self.train_cpus is not None and self.train_cpus < 1:
            raise LabError(f"ExecutorConfig.train_cpus must be >= 1, got {self.train_cpus}")
        if self.train_gpus < 0:
            raise LabError(f"ExecutorConfig.train_gpus must be >= 0, got {self.train_gpus}")
        if self.address is not None and self.kind != "ray":
            raise LabError("ExecutorConfig.address (--ray-address) needs the ray executor")
        if self.address is not None and self.workers is not None:
            raise LabError("ExecutorConfig.workers (--workers) sizes a Ray instance started here, not a cluster")
        if self.train_gpus and self.kind != "ray":
            raise LabError("ExecutorConfig.train_gpus needs the ray executor")
        if self.kind == "ray" and importlib.util.find_spec("ray") is None:
            raise LabError(RAY_MISSING)

    def inline(self) -> bool:
        """Whether tasks run in this process, one after another."""
        return self.kind == "local" and (self.workers or 1) == 1

    def training_threads(self) -> int:
        """Cores and torch threads of a training task."""
        if self.train_cpus is not None:
            return self.train_cpus
        import torch

        return torch.get_num_threads()


Done = Callable[[Job, Any, float], None]
"""done(task, result, seconds): called on the driver as each task finishes."""


def resolve(args: tuple[Any, ...], results: dict[str, Any]) -> list[Any]:
    """The arguments with each Need replaced by the result of its task."""
    return [results[a.key] if isinstance(a, Need) else a for a in args]


def quiet(line: str) -> None:
    """The `say` of a task on a worker: its lines would go to the worker's log, not to the user."""


def call(fn: Callable[..., Any], threads: int | None, *args: Any, **after: Any) -> tuple[Any, float]:
    """Runs one task on a worker with `threads` torch / ONNX Runtime threads; returns (result, seconds).
    `after` holds the results of the tasks it only runs after (on Ray, refs it waits for), unused."""
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    start = time.perf_counter()
    value = fn(*args, say=quiet)
    return value, time.perf_counter() - start


def failure_report(tasks: Sequence[Job], errors: dict[str, str]) -> list[Failed]:
    """The failed tasks in graph order; a task whose input failed says so instead of repeating its error."""
    failed: list[Failed] = []
    seen: set[str] = set()
    for task in tasks:
        upstream = [k for k in task.needs() if k in seen]
        if upstream:
            failed.append(Failed(key=task.key, error=f"not run: {upstream[0]} failed"))
        elif task.key in errors:
            failed.append(Failed(key=task.key, error=errors[task.key]))
        else:
            continue
        seen.add(task.key)
    return failed


def threads_per_worker(workers: int) -> int:
    """Cores for each of `workers` processes' inference threads (at least 1)."""
    return max(1, (os.cpu_count() or 1) // workers)
