"""The local pool's workers do not outlive a study killed outright (SIGKILL): they exit within seconds."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

SCRIPT = """
import os, sys, time
from demotape.lab._pool import _pool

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
