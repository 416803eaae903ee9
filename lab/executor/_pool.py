"""The local executor with N workers: spawned processes ("spawn": MuJoCo's EGL context does not survive a fork),
N cores shared out by the cores each task asks for. A task that fails (an error, or its worker killed) is
retried once; a second failure is reported instead of ending the whole run. A worker whose study process
is gone exits within a second (`watch_parent`). A study interrupted (Ctrl-C, or SIGTERM to its process
alone, as `timeout` or `kill PID` sends it) interrupts the tasks in flight the same way, so each stops where
Ctrl-C would stop it, having saved what it had, and the study exits in seconds instead of waiting for them.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from .jobs import RETRIES, Done, Failed, Job, call, failure_report, resolve


def run_pool(tasks: Sequence[Job], workers: int, done: Done, say: Callable[[str], None]) -> list[Failed]:
    """The tasks on `workers` spawned processes; a task starts once its inputs are done and its cores free
    (a task asking for more cores than the pool has takes all of them)."""
    results: dict[str, Any] = {}
    errors: dict[str, str] = {}
    attempts: dict[str, int] = {}
    waiting = list(tasks)
    running: dict[Future[tuple[Any, float]], Job] = {}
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
                    running[pool.submit(call, task.fn, task.threads, *resolve(task.args, results))] = task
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
    except BaseException:
        _interrupt(pool)
        raise
    finally:
        pool.shutdown(cancel_futures=True)
    return failure_report(tasks, errors)


def _interrupt(pool: ProcessPoolExecutor) -> None:
    """Interrupts the pool's busy workers (SIGTERM, which `watch_parent` makes a KeyboardInterrupt there), so the
    shutdown that follows waits seconds, not for a training to finish."""
    # The executor's own map of its worker processes (private, but stable since 3.8; absent before any submit).
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        if process.is_alive():
            with contextlib.suppress(ProcessLookupError):  # it exited meanwhile
                os.kill(process.pid, signal.SIGTERM)


def _pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        workers, multiprocessing.get_context("spawn"), initializer=watch_parent, initargs=(os.getpid(),)
    )


PARENT_POLL_S = 1.0


def watch_parent(parent: int) -> None:
    """A worker's initializer: exits the worker once the process that started it is gone. A study killed
    outright (SIGKILL, an OOM kill) cannot shut its pool down, and its workers would otherwise go on training
    or deploying for minutes, holding the cores the next run needs."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="demotape-parent-watch", daemon=True).start()
    # The study interrupting its tasks (`_interrupt`) reaches the running task as Ctrl-C would; once. A worker
    # whose task is already stopping on the terminal's Ctrl-C (SIGINT reaches every process of the group)
    # ignores both from then on, so a second signal cannot break off the saving it is doing.
    signal.signal(signal.SIGTERM, _interrupted)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupted)


def _interrupted(signum: int, frame: object) -> None:
    """A worker's SIGTERM (and SIGINT) handler: the running task stops as at Ctrl-C; later signals are ignored."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def _retry_or_fail(
    task: Job, attempts: dict[str, int], errors: dict[str, str], waiting: list[Job], error: str, say: Any
) -> None:
    if attempts.get(task.key, 0) <= RETRIES:
        say(f"    {task.key} failed ({error}); retrying")
        waiting.insert(0, task)
    else:
        errors[task.key] = error
        say(f"    {task.key} failed again: {error}")
