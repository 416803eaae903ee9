"""The ray executor: each task a Ray task, its inputs the object refs of the tasks it needs.

Ray schedules a task once its inputs exist and a node has the cores (and GPUs) it declares; a task whose
worker dies, or that raises, is retried once (`max_retries=1, retry_exceptions=True`), then reported. What
the tasks return is small (a path, a trial's outcome, a report); everything else they write as files in the
study directory, which on a cluster is a filesystem every node mounts at the same path (docs/scale-out.md).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from ..errors import LabError
from .jobs import RAY_MISSING, RETRIES, Done, ExecutorConfig, Failed, Job, Need, call, failure_report

# A local instance's object store holds a study's small results only; Ray's default takes 30% of the memory.
OBJECT_STORE_BYTES = 128 * 1024**2


def import_ray() -> Any:
    """The ray module, or a LabError that names the extra to install."""
    try:
        import ray
    except ImportError:
        raise LabError(RAY_MISSING) from None
    return ray


def run_on_ray(tasks: Sequence[Job], executor: ExecutorConfig, done: Done, say: Callable[[str], None]) -> list[Failed]:
    """Runs the tasks on Ray (a Ray instance started here, or `executor.address`); see run_tasks."""
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        local = executor.address is None
        if local:
            # Ray starts its workers 15 nice levels below the driver; here they do all of the study's work, so
            # they run at the driver's priority (on a shared machine the default starves them).
            os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(
            address=executor.address,
            num_cpus=executor.workers if local else None,
            object_store_memory=OBJECT_STORE_BYTES if local else None,
            include_dashboard=False,
            log_to_driver=False,  # a worker's lines are in its log; errors come back with their task
        )
    try:
        _check_fits(ray, tasks)
        return _submit_and_wait(ray, tasks, done, say)
    finally:
        if started:
            ray.shutdown()


def _check_fits(ray: Any, tasks: Sequence[Job]) -> None:
    """A task no node can hold would wait forever: say so instead."""
    nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
    for task in tasks:
        if not any(r.get("CPU", 0) >= task.cpus and r.get("GPU", 0) >= task.gpus for r in nodes):
            most = max((r.get("CPU", 0) for r in nodes), default=0)
            raise LabError(
                f"task {task.key} asks for {task.cpus} cores and {task.gpus:g} GPUs; no Ray node has them "
                f"(the largest has {most:g} cores): lower --train-cpus or add a node"
            )


def _submit_and_wait(ray: Any, tasks: Sequence[Job], done: Done, say: Callable[[str], None]) -> list[Failed]:
    remote = ray.remote(call)
    values: dict[str, Any] = {}  # key -> the ref of its result, which the tasks after it take as an input
    pending: dict[Any, tuple[Job, Any]] = {}  # the ref of its seconds -> (task, the ref of its result)
    for task in tasks:
        args = [values[a.key] if isinstance(a, Need) else a for a in task.args]
        value, seconds = remote.options(
            name=task.key,
            num_cpus=task.cpus,
            num_gpus=task.gpus,
            num_returns=2,
            max_retries=RETRIES,
            retry_exceptions=True,
        ).remote(task.fn, task.threads, *args, **{f"after_{k}": values[key] for k, key in enumerate(task.after)})
        values[task.key] = value
        pending[seconds] = (task, value)
        if task.note:
            say(f"{task.note} (queued)")
    errors: dict[str, str] = {}
    while pending:
        # A timeout, so that Ctrl-C and SIGTERM reach this process between waits (a bare wait blocks them).
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
        if not ready:
            continue
        task, value = pending.pop(ready[0])
        try:
            result, took = ray.get([value, ready[0]])
        except ray.exceptions.RayError as err:
            errors[task.key] = _message(err)
            if not any(k in errors for k in task.needs()):
                say(f"    {task.key} failed twice: {errors[task.key]}")
            continue
        done(task, result, took)
    return failure_report(tasks, errors)


def _message(err: Exception) -> str:
    """One line: the task's own error where it raised one, else what Ray says (a worker that died)."""
    cause = getattr(err, "cause", None)
    if cause is not None:
        return " ".join(f"{type(cause).__name__}: {cause}".split())
    lines = [line for line in str(err).splitlines() if line.strip()]
    return " ".join(f"{type(err).__name__}: {lines[0] if lines else ''}".split())
