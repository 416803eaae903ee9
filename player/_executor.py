"""A study (or one deployment) as a graph of tasks, run in this process, in a process pool, or on Ray.

A task is a module-level function with plain arguments; an argument `Need(key)` is the result of the task of
that key, which therefore runs first. Every task reads and writes files in the study directory (the results a
task returns are small: a path, a trial's outcome, a report), so a study is the same files whichever
executor ran it, and a rerun skips what those files say is done.

- "local", one worker (the default): every task in this process, in the order given; an error stops the run
  as it always did.
- "local", N workers: spawned processes ("spawn": MuJoCo's EGL context does not survive a fork), N cores
  shared out by the cores each task asks for.
- "ray": each task a Ray task with its cores (and GPUs) declared, on a local Ray instance or a cluster
  (`_ray_exec.py`).

On the pool and on Ray a task that fails (an error, or its worker killed) is retried once; a second failure
is reported (`Failed`), and the tasks after it are not run, instead of ending the whole run.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, NamedTuple

from .errors import PlayerError

EXECUTORS = ("local", "ray")
RETRIES = 1  # a task that fails is run once more, then reported
RAY_MISSING = "the ray executor needs Ray: pip install 'demotape[ray]'"


@dataclass(frozen=True)
class Need:
    """An argument of a task: the result of the task `key` (which runs first)."""

    key: str


@dataclass(frozen=True)
class Task:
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
            raise PlayerError(f"unknown executor {self.kind!r}; choose from {', '.join(EXECUTORS)}")
        if self.workers is not None and self.workers < 1:
            raise PlayerError(f"ExecutorConfig.workers must be >= 1, got {self.workers}")
        if self.train_cpus is not None and self.train_cpus < 1:
            raise PlayerError(f"ExecutorConfig.train_cpus must be >= 1, got {self.train_cpus}")
        if self.train_gpus < 0:
            raise PlayerError(f"ExecutorConfig.train_gpus must be >= 0, got {self.train_gpus}")
        if self.address is not None and self.kind != "ray":
            raise PlayerError("ExecutorConfig.address (--ray-address) needs the ray executor")
        if self.address is not None and self.workers is not None:
            raise PlayerError("ExecutorConfig.workers (--workers) sizes a Ray instance started here, not a cluster")
        if self.train_gpus and self.kind != "ray":
            raise PlayerError("ExecutorConfig.train_gpus needs the ray executor")
        if self.kind == "ray" and importlib.util.find_spec("ray") is None:
            raise PlayerError(RAY_MISSING)

    def inline(self) -> bool:
        """Whether tasks run in this process, one after another."""
        return self.kind == "local" and (self.workers or 1) == 1

    def training_threads(self) -> int:
        """Cores and torch threads of a training task."""
        if self.train_cpus is not None:
            return self.train_cpus
        import torch

        return torch.get_num_threads()


Done = Callable[[Task, Any, float], None]


def run_tasks(tasks: Sequence[Task], executor: ExecutorConfig, done: Done, say: Callable[[str], None]) -> list[Failed]:
    """Runs `tasks` (each after the tasks it needs, which come earlier in the list) on `executor`; calls
    done(task, result, seconds) on this process as each one finishes; returns the tasks that failed.

    Raises:
        PlayerError: a graph whose task needs a later or unknown one; the ray executor without Ray installed.
    """
    keys: set[str] = set()
    for task in tasks:
        if task.key in keys or any(k not in keys for k in task.needs()):
            raise PlayerError(f"task {task.key}: a repeated key, or it needs a task not before it in the list")
        keys.add(task.key)
    if not tasks:
        return []
    if executor.inline():
        results: dict[str, Any] = {}
        for task in tasks:
            if task.note:
                say(task.note)
            start = time.perf_counter()
            results[task.key] = task.fn(*_resolve(task.args, results), say=say)
            done(task, results[task.key], time.perf_counter() - start)
        return []
    if executor.kind == "ray":
        from ._ray_exec import run_on_ray

        return run_on_ray(tasks, executor, done, say)
    return _run_pool(tasks, executor.workers or 1, done, say)


def _resolve(args: tuple[Any, ...], results: dict[str, Any]) -> list[Any]:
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


def failure_report(tasks: Sequence[Task], errors: dict[str, str]) -> list[Failed]:
    """The failed tasks in graph order; a task whose input failed says so instead of repeating its error."""
    failed: list[Failed] = []
    seen: set[str] = set()
    for task in tasks:
        upstream = [k for k in task.needs() if k in seen]
        if upstream:
            failed.append(Failed(task.key, f"not run: {upstream[0]} failed"))
        elif task.key in errors:
            failed.append(Failed(task.key, errors[task.key]))
        else:
            continue
        seen.add(task.key)
    return failed


def _run_pool(tasks: Sequence[Task], workers: int, done: Done, say: Callable[[str], None]) -> list[Failed]:
    """The tasks on `workers` spawned processes; a task starts once its inputs are done and its cores free
    (a task asking for more cores than the pool has takes all of them)."""
    results: dict[str, Any] = {}
    errors: dict[str, str] = {}
    attempts: dict[str, int] = {}
    waiting = list(tasks)
    running: dict[Future[tuple[Any, float]], Task] = {}
    pool = _pool(workers)
    try:
        while waiting or running:
            free = workers - sum(min(t.cpus, workers) for t in running.values())
            for task in list(waiting):
                needs = task.needs()
                if any(k in errors for k in needs):
                    waiting.remove(task)
                    errors[task.key] = "not run"  # failure_report names the input that failed
                elif all(k in results for k in needs) and min(task.cpus, workers) <= free:
                    waiting.remove(task)
                    free -= min(task.cpus, workers)
                    attempts[task.key] = attempts.get(task.key, 0) + 1
                    if task.note and attempts[task.key] == 1:
                        say(task.note)
                    running[pool.submit(call, task.fn, task.threads, *_resolve(task.args, results))] = task
            if not running:
                continue  # tasks were settled as not run; look again
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                task = running.pop(future)
                try:
                    value, seconds = future.result()
                except BrokenProcessPool:
                    # A worker died (killed, out of memory): every task in flight is lost with the pool.
                    pool.shutdown(cancel_futures=True)
                    pool = _pool(workers)
                    for lost in [task, *running.values()]:
                        _retry_or_fail(lost, attempts, errors, waiting, "its worker process died", say)
                    running.clear()
                    break
                except Exception as err:
                    # The worker boundary, like the CLI's top level: a task's error, whatever its type, is
                    # reported with the task instead of ending every other task of the study.
                    _retry_or_fail(task, attempts, errors, waiting, f"{type(err).__name__}: {err}", say)
                    continue
                results[task.key] = value
                done(task, value, seconds)
    finally:
        pool.shutdown(cancel_futures=True)
    return failure_report(tasks, errors)


def _pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(workers, multiprocessing.get_context("spawn"))


def _retry_or_fail(
    task: Task, attempts: dict[str, int], errors: dict[str, str], waiting: list[Task], error: str, say: Any
) -> None:
    if attempts.get(task.key, 0) <= RETRIES:
        say(f"    {task.key} failed ({error}); retrying")
        waiting.insert(0, task)
    else:
        errors[task.key] = error
        say(f"    {task.key} failed again: {error}")


def threads_per_worker(workers: int) -> int:
    """Cores for each of `workers` processes' inference threads (at least 1)."""
    return max(1, (os.cpu_count() or 1) // workers)
