"""SIGKILL during `slice`: a shard directory is complete or absent, and the next slice tidies what was left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from demotape.dataset import Shard
from demotape.recorder import RecordResult

MINUTES = "0.1,0.2,0.3,0.4,0.5,0.6"


def _slice(session: Path, out: Path) -> subprocess.Popen[bytes]:
    argv = [sys.executable, "-m", "demotape", "slice", str(session), "--out", str(out), "--minutes", MINUTES]
    return subprocess.Popen([*argv, "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_a_killed_slice_leaves_no_partial_shard(session: RecordResult, tmp_path: Path) -> None:
    out = tmp_path / "shards"
    # Time an uninterrupted slice, then kill others at moments spread over its run.
    t0 = time.monotonic()
    assert _slice(session.path, tmp_path / "whole").wait(timeout=300) == 0
    whole = time.monotonic() - t0
    before = session.path.read_bytes()
    killed_early = 0
    for k in range(4):
        child = _slice(session.path, out)
        time.sleep(whole * (0.35 + 0.15 * k))
        child.send_signal(signal.SIGKILL)
        child.wait()
        killed_early += child.returncode == -signal.SIGKILL
        for d in out.iterdir() if out.exists() else ():
            if not d.name.startswith("."):
                Shard(d).verify()  # anything under a shard's name is a whole, verified shard
    assert killed_early >= 1, "every slice finished before its kill"
    assert session.path.read_bytes() == before
    # A rerun replaces the survivors, removes the temporaries and gives the uninterrupted result.
    argv = [sys.executable, "-m", "demotape", "slice", str(session.path), "--out", str(out), "--minutes", MINUTES]
    assert subprocess.run([*argv, "--quiet", "--force"], capture_output=True).returncode == 0
    assert sorted(os.listdir(out)) == sorted(os.listdir(tmp_path / "whole"))
    for d in out.iterdir():
        assert Shard(d).manifest["frames"] == Shard(tmp_path / "whole" / d.name).manifest["frames"]
