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
  (`_ray.py`).

On the pool and on Ray a task that fails (an error, or its worker killed) is retried once; a second failure
is reported (`Failed`), and the tasks after it are not run, instead of ending the whole run.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from ..errors import LabError
from ._pool import run_pool
from .jobs import Done, ExecutorConfig, Failed, Job, resolve


def run_tasks(tasks: Sequence[Job], executor: ExecutorConfig, done: Done, say: Callable[[str], None]) -> list[Failed]:
    """Runs `tasks` (each after the tasks it needs, which come earlier in the list) on `executor`; calls
    done(task, result, seconds) on this process as each one finishes; returns the tasks that failed.

    Raises:
        LabError: a graph whose task needs a later or unknown one; the ray executor without Ray installed.
    """
    keys: set[str] = set()
    for task in tasks:
        if task.key in keys or any(k not in keys for k in task.needs()):
            raise LabError(f"task {task.key}: a repeated key, or it needs a task not before it in the list")
        keys.add(task.key)
    if not tasks:
        return []
    if executor.inline():
        results: dict[str, Any] = {}
        for task in tasks:
            if task.note:
                say(task.note)
            start = time.perf_counter()
            results[task.key] = task.fn(*resolve(task.args, results), say=say)
            done(task, results[task.key], time.perf_counter() - start)
        return []
    if executor.kind == "ray":
        from ._ray import run_on_ray

        return run_on_ray(tasks, executor, done, say)
    return run_pool(tasks, executor.workers or 1, done, say)
