"""Benchmark: slicing 20 minutes of 30 Hz sessions into 5 shards vs a bare `mcap` iteration over the files.

Target (issue #3): slice throughput >= 0.5x that of iterating every message with the mcap library's reader
(no decoding), measured in the same run; the ratio is bare time / slice time (medians).

    python benchmarks/slice_speed.py [--inputs SESSION.mcap ...] [--repeats 3]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from _common import bare_mcap_iteration, median_seconds, sessions

from demotape.dataset import SliceConfig, slice_sessions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = sessions(args.inputs, Path(tmp) / "rec")
        out = Path(tmp) / "shards"
        messages = bare_mcap_iteration(paths)  # warms the page cache for both
        bare = median_seconds(lambda: bare_mcap_iteration(paths), args.repeats)

        def run_slice() -> None:
            shutil.rmtree(out, ignore_errors=True)
            slice_sessions(SliceConfig(tuple(paths), out), warn=lambda line: None)

        sliced = median_seconds(run_slice, args.repeats)
        shards = slice_sessions(SliceConfig(tuple(paths), out, force=True), warn=lambda line: None)
    size = sum(p.stat().st_size for p in paths) if args.inputs else None
    print(f"inputs: {len(paths)} file(s), {messages} messages" + (f", {size / 1e6:.0f} MB" if size else ""))
    for s in shards:
        print(f"  {s.name}: {s.images} images, {s.demo_minutes:g} demo min, {s.recorded_s:.0f} s recorded")
    print(f"bare mcap iteration: {bare:.2f} s; slice into {len(shards)} shards: {sliced:.2f} s")
    print(f"throughput ratio slice / bare: {bare / sliced:.2f} (target >= 0.5)")


if __name__ == "__main__":
    main()
