"""Benchmark: SIGKILL a realtime recording at random moments, recover, and report the worst loss.

Target: a recording killed at any moment loses at most the last second (every camera frame captured more
than 1 s before the kill survives `demotape recover`). In `--realtime` mode the session clock is the wall
clock, so the loss is measured directly: kill time minus the last recovered frame's stamp. The baseline
ratio is the loss against the writer's 1 s budget.

    python benchmarks/crash_loss.py [--kills 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader

from demotape.recorder.recover import recover


def kill_once(out: Path, after_s: float) -> float:
    """Records, SIGKILLs after `after_s`, recovers; returns the loss [s] (kill time - last frame)."""
    cmd = [
        sys.executable,
        "-m",
        "demotape",
        "record",
        "--out",
        str(out),
        "--minutes",
        "5",
        "--realtime",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not list(out.glob("*.mcap.part")):
        if proc.poll() is not None:
            raise SystemExit("the recorder exited before it started writing")
        time.sleep(0.01)
    time.sleep(after_s)
    killed_at = time.time_ns()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    (part,) = out.glob("*.mcap.part")
    report = recover(part, out / "fixed.mcap")
    with open(report.output, "rb") as f:
        last = max(m.log_time for _, _, m in make_reader(f).iter_messages(topics=["/camera/image/compressed"]))
    return (killed_at - last) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    losses = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.kills):
            after = rng.uniform(0.2, 6.0)
            loss = kill_once(Path(tmp) / f"k{i}", after)
            losses.append(loss)
            print(f"kill {i + 1:2d} after {after:4.2f} s: lost the last {loss:.3f} s")
    worst = max(losses)
    print(
        f"kills: {len(losses)}; loss median {statistics.median(losses):.3f} s, worst {worst:.3f} s "
        f"(ratio to the 1 s budget: {worst / 1.0:.2f}); {'PASS' if worst <= 1.0 else 'FAIL'}"
    )


if __name__ == "__main__":
    main()
