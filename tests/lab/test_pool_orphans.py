"""The local pool's workers do not outlive a study killed outright (SIGKILL): they exit within seconds."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

SCRIPT = """
import os, sys, time
from demotape.lab.executor._pool import _pool

def main():
    pool = _pool(1)
    worker = pool.submit(os.getpid).result()
    pool.submit(time.sleep, 120)  # the worker is busy when the study dies
    print(worker, flush=True)
    time.sleep(120)

if __name__ == "__main__":
    main()
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie has exited; only its entry waits to be reaped
        return f.read().split(")")[-1].split()[0] != "Z"


def test_a_worker_exits_when_its_study_is_killed(tmp_path) -> None:  # type: ignore[no-untyped-def]
    script = tmp_path / "study.py"
    script.write_text(SCRIPT)
    study = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        assert study.stdout is not None
        worker = int(study.stdout.readline())
        assert _alive(worker)
        study.send_signal(signal.SIGKILL)
        study.wait(10)
        deadline = time.monotonic() + 10
        while _alive(worker) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(worker), "the worker outlived its study"
    finally:
        study.kill()


INTERRUPTED = """
import signal, sys, time
from pathlib import Path
from demotape.lab.executor._pool import run_pool
from demotape.lab.executor.jobs import Job


def busy(marker, say=None):
    try:
        print("started", flush=True)
        time.sleep(120)
    except KeyboardInterrupt:
        Path(marker).write_text("saved")  # what a training or a recording does on Ctrl-C
        raise


def stop(signum, frame):  # the CLI's: SIGTERM ends a run as Ctrl-C does
    raise KeyboardInterrupt


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, stop)
    try:
        run_pool([Job("busy", busy, (sys.argv[1],))], 1, lambda *a: None, print)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
"""


def test_a_study_stopped_with_sigterm_interrupts_its_tasks_and_exits(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`kill PID` or `timeout` signals the study's process alone: its pool used to wait for the running
    task (a whole training) before the study could exit."""
    script, marker = tmp_path / "study.py", tmp_path / "marker"
    script.write_text(INTERRUPTED)
    # SIGINT ignored, as under nohup or `&` in a script: only the study's own SIGTERM can reach the worker
    study = subprocess.Popen(
        [sys.executable, str(script), str(marker)],
        stdout=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        assert study.stdout is not None
        assert study.stdout.readline().strip() == "started"
        start = time.monotonic()
        study.send_signal(signal.SIGTERM)
        out, _ = study.communicate(timeout=30)
        assert time.monotonic() - start < 15
        assert "interrupted" in out and study.returncode == 0
        assert marker.read_text() == "saved", "the worker's task was not interrupted"
    finally:
        study.kill()
