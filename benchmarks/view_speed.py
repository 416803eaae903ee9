"""Benchmark: `demotape view --save` of a 20-minute session (no policy).

Target (issue #5): <= 10 s. The baseline is a bare mcap iteration over the same file (every message read,
none decoded), in the same run; the ratio says what logging to Rerun costs on top of reading.

    python benchmarks/view_speed.py [--inputs SESSION.mcap]
"""

from __future__ import annotations

import argparse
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
        times = []
        for k in range(args.repeats):
            out = Path(tmp) / f"s{k}.rrd"
            start = time.perf_counter()
            view(path, save=out)
            times.append(time.perf_counter() - start)
            size = out.stat().st_size
        times.sort()
        median = times[len(times) // 2]
    print(f"session {path.name}: {path.stat().st_size / 1e6:.0f} MB -> .rrd {size / 1e6:.0f} MB")
    print(
        f"view --save: {median:.2f} s (median of {args.repeats}; target <= 10 s); bare mcap iteration "
        f"{bare_s:.2f} s; ratio {median / bare_s:.2f}"
    )


if __name__ == "__main__":
    main()
