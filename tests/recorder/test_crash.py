"""A recording killed with SIGKILL loses at most the last second, after `demotape recover`."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from demotape.recorder.recover import recover

PERIOD_NS = 1e9 / 30


def _image_stamps(path: Path) -> np.ndarray:
    with open(path, "rb") as f:
        stamps = [m.log_time for _, _, m in make_reader(f).iter_messages(topics=["/camera/image/compressed"])]
    return np.array(stamps, dtype=np.int64)


def _start_recording(out: Path) -> subprocess.Popen[str]:
    """Starts a realtime CLI recording and returns once its .part file exists."""
    cmd = [sys.executable, "-m", "demotape", "record", "--out", str(out), "--minutes", "1", "--realtime"]
    proc = subprocess.Popen(
        [*cmd, "--quiet", "--camera-size", "64"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 60
    while not list(out.glob("*.mcap.part")):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"recording never started: {proc.communicate()[1]}")
        time.sleep(0.02)
    return proc


def _record_and_kill(out: Path, after_s: float) -> tuple[Path, int]:
    proc = _start_recording(out)
    time.sleep(after_s)
    killed_at = time.time_ns()
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)
    (part,) = out.glob("*.mcap.part")
    return part, killed_at


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    rng = random.Random(1234)
    for i in range(3):
        out = tmp_path / f"kill{i}"
        part, killed_at = _record_and_kill(out, rng.uniform(1.5, 4.0))
        report = recover(part, out / "fixed.mcap")
        stamps = _image_stamps(report.output)
        assert len(stamps) > 0
        # Every 30 Hz tick from the first frame on is there: no holes.
        assert set(np.diff(stamps)) <= {33_333_333, 33_333_334}
        # In realtime mode the session clock is the wall clock: every frame captured more than 1 s before
        # the kill is present, so the last kept frame is at most 1 s (plus one period) older than the kill.
        assert stamps[-1] >= killed_at - 1e9 - PERIOD_NS, (killed_at - stamps[-1]) / 1e9


def test_sigterm_finishes_a_complete_file(tmp_path: Path) -> None:
    proc = _start_recording(tmp_path)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130
    path = Path(out.strip().splitlines()[-1])
    assert path.exists() and not list(tmp_path.glob("*.part"))
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert reader.get_summary() is not None
    assert meta["demotape.summary"]["ended"] == "interrupted"
    assert len(_image_stamps(path)) == int(meta["demotape.summary"]["frames"]) > 0
