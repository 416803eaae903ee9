"""The executor wing: the task model of a study or a deployment (`jobs.py`: tasks, their inputs, the executor
settings, what failed) and where the tasks run (`run.py`: in this process, on a process pool or on Ray)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .jobs import EXECUTORS, ExecutorConfig, Failed, Job, Need, threads_per_worker
    from .run import run_tasks

__all__ = [
    "EXECUTORS",
    "ExecutorConfig",
    "Failed",
    "Job",
    "Need",
    "run_tasks",
    "threads_per_worker",
]

__getattr__, __dir__ = exports(__name__, __file__)
