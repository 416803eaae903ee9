"""Benchmark: N trainings one after another with every core, against the same N side by side with one thread each.

The question (issue #21): a study with `members = 2` trains two runs a seed; would the executor finish them
sooner running both at once, one torch thread each, than one after another with all the threads? Each run
is `demotape train --preset fast` (what a study trains) for `--epochs` epochs on the same shard, a separate
process; the side-by-side runs get OMP_NUM_THREADS=1. The baseline is the sequential runs, in the same
script. A ratio above 1 means side by side is faster.

    python benchmarks/train_side_by_side.py [--shard SHARD | --inputs SESSION.mcap ...] [--runs 2] [--epochs 2]

Without --shard it records a session and slices a shard of about --images images (16 demo minutes of the
shelf give 3281). Keep the shard and the epochs near a study's: on a tiny one (400 images, 1 epoch) the
runs' start-up (imports, decoding the images into the cache) is most of each run and overlaps side by
side, which reads 1.58 here where a study-sized shard reads 1.05.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import sessions, shard_of_about


def command(shard: Path, out: Path, epochs: int, seed: int) -> list[str]:
    return [sys.executable, "-m", "demotape", "train", str(shard), "--preset", "fast", "--out", str(out),
            "--epochs", str(epochs), "--seed", str(seed), "--force", "--quiet"]  # fmt: skip


def sequential(shard: Path, out: Path, runs: int, epochs: int) -> float:
    start = time.perf_counter()
    for k in range(runs):
        subprocess.run(command(shard, out / f"seq-{k}", epochs, k), check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def side_by_side(shard: Path, out: Path, runs: int, epochs: int) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    start = time.perf_counter()
    procs = [
        subprocess.Popen(command(shard, out / f"par-{k}", epochs, k), env=env, stdout=subprocess.DEVNULL)
        for k in range(runs)
    ]
    codes = [proc.wait() for proc in procs]  # every run ends before the first failure is reported
    if any(codes):
        raise SystemExit(f"a side-by-side training failed (exit codes {codes})")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shard", type=Path, help="an existing shard directory (default: slice a fresh one)")
    parser.add_argument("--inputs", nargs="*", type=Path, help="session files to slice (default: record one)")
    parser.add_argument("--images", type=int, default=3300, help="about this many images in a fresh shard")
    parser.add_argument("--runs", type=int, default=2, help="trainings each way (a study's members)")
    parser.add_argument("--epochs", type=int, default=2, help="epochs of each training")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        shard = args.shard
        if shard is None:
            shard = shard_of_about(sessions(args.inputs, out / "rec"), out, args.images)[0].path
        print(f"{args.runs} trainings of {args.epochs} epochs on {shard}, {os.cpu_count()} cores", flush=True)
        seq = sequential(shard, out, args.runs, args.epochs)
        print(f"one after another, all threads each: {seq:.1f} s", flush=True)
        par = side_by_side(shard, out, args.runs, args.epochs)
        print(f"side by side, one thread each:      {par:.1f} s")
        print(f"ratio (sequential / side by side): {seq / par:.2f} (above 1: side by side is faster)")


if __name__ == "__main__":
    main()
