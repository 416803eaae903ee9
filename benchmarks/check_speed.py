"""Benchmark: `demotape check` on a 20-minute session vs a bare `mcap` iteration of the same file.

The ratio is check time / bare time (medians of --repeats runs, measured in the same run; lower is better):
what a quality report costs beyond reading every message once with the mcap library (no decoding). check
also decodes the header stamps and twists, hashes every JPEG and decodes it at 1/8 scale (the near-identical
frames test; `--frozen-diff 0` skips that).

    python benchmarks/check_speed.py [--inputs SESSION.mcap ...] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _common import bare_mcap_iteration, median_seconds, sessions

from demotape.dataset.check import check
from demotape.recorder.config import CheckConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = sessions(args.inputs, Path(tmp) / "rec")
        messages = bare_mcap_iteration(paths)  # warms the page cache for both
        bare = median_seconds(lambda: bare_mcap_iteration(paths), args.repeats)
        checked = median_seconds(lambda: check(paths), args.repeats)
        bytes_only = median_seconds(lambda: check(paths, CheckConfig(frozen_diff=0)), args.repeats)
        report = check(paths)
    size = sum(p.stat().st_size for p in paths)
    print(f"inputs: {len(paths)} file(s), {messages} messages, {size / 1e6:.0f} MB")
    for r in report.inputs:
        kinds = sorted({f.check for f in r.findings})
        print(f"  {r.path.name}: {len(r.demos)} demos, {len(r.findings)} findings {kinds or ''}")
    print(f"bare mcap iteration: {bare:.2f} s; check: {checked:.2f} s; check --frozen-diff 0: {bytes_only:.2f} s")
    print(f"time ratio check / bare: {checked / bare:.2f} (bytes-only frozen test: {bytes_only / bare:.2f})")


if __name__ == "__main__":
    main()
