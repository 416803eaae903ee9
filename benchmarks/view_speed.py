"""Benchmark: `demotape view --save` of a 20-minute session (no policy), with the arm drawn.

Target (issues #5, #14): <= 10 s with the arm. Two baselines in the same run: the view without the arm (the
view before #14; the ratio is what the arm and its joint states cost) and a bare mcap iteration over the
same file (every message read, none decoded: what logging to Rerun costs on top of reading).

    python benchmarks/view_speed.py [--inputs SESSION.mcap]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from _common import bare_mcap_iteration, median_seconds, sessions

from demotape.player import view


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        (path,) = sessions(args.inputs, Path(tmp) / "rec")[:1]

        bare_s = median_seconds(lambda: bare_mcap_iteration([path]), args.repeats)
        times: dict[bool, list[float]] = {True: [], False: []}
        size = {}
        for k in range(args.repeats):
            for arm in (False, True):  # interleaved, so a busy spell on a shared machine hits both alike
                out = Path(tmp) / f"s{k}-{arm}.rrd"
                start = time.perf_counter()
                view(path, save=out, arm=arm)
                times[arm].append(time.perf_counter() - start)
                size[arm] = out.stat().st_size
                out.unlink()
        with_arm, without = (statistics.median(times[a]) for a in (True, False))
    print(f"session {path.name}: {path.stat().st_size / 1e6:.0f} MB -> .rrd {size[True] / 1e6:.0f} MB with the arm")
    print(
        f"view --save with the arm: {with_arm:.2f} s (median of {args.repeats}; target <= 10 s); without the arm "
        f"{without:.2f} s: ratio {with_arm / without:.2f}; bare mcap iteration {bare_s:.2f} s: ratio "
        f"{with_arm / bare_s:.2f}"
    )


if __name__ == "__main__":
    main()
