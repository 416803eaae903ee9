"""Benchmark: record a 20-minute sim session; check zero dropped camera frames from the file.

Target (issue #2): a 20-minute session records in <= 3 minutes of real time on a 2-core machine, with
every 30 Hz tick holding exactly one image. The ratio printed is demotape's cost per tick against a bare
library loop (MuJoCo render + OpenCV JPEG + mcap write, no teacher, IK, safety, CDR or threads), measured
in the same process, so it holds on a noisy machine.

    python benchmarks/record_speed.py [--minutes 20] [--baseline-frames 1800]
"""

from __future__ import annotations

import argparse
import io
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from demotape.recorder import RecordConfig, record_session
from demotape.robot import SimConfig, SimRobot


def bare_loop(frames: int) -> float:
    """Seconds per frame of the bare libraries doing the irreducible work: render, encode, write."""
    with SimRobot(SimConfig()) as sim:
        sim.render()  # renderer warm-up outside the timing
        writer = Writer(io.BytesIO())
        writer.start()
        channel = writer.register_channel("/img", "jpeg", 0)
        start = time.perf_counter()
        for k in range(frames):
            image = sim.render()  # update_scene + render of mujoco.Renderer, nothing else
            _, jpeg = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
            writer.add_message(channel, k, jpeg.tobytes(), k)
        writer.finish()
        return (time.perf_counter() - start) / frames


def check_file(path: Path, expected: int) -> tuple[int, int]:
    """(images, dropped ticks) read back from the file."""
    with open(path, "rb") as f:
        stamps = np.array([m.log_time for _, _, m in make_reader(f).iter_messages(topics=["/camera/image/compressed"])])
    gaps = np.diff(stamps)
    period = 1e9 / 30
    dropped = int(np.sum(np.round(gaps / period) - 1)) + (expected - len(stamps))
    return len(stamps), dropped


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=20.0)
    parser.add_argument("--baseline-frames", type=int, default=1800)
    parser.add_argument("--repeats", type=int, default=3, help="baseline repeats (median reported)")
    args = parser.parse_args()
    bare = statistics.median(bare_loop(args.baseline_frames) for _ in range(args.repeats))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        result = record_session(RecordConfig(out_dir=Path(tmp), minutes=args.minutes))
        wall = time.perf_counter() - start
        expected = round(args.minutes * 60 * 30)
        images, dropped = check_file(result.path, expected)
        size = result.path.stat().st_size
    per_tick = wall / result.frames
    print(
        f"session: {args.minutes:g} min session clock, {result.frames} ticks, {result.demos} demos, "
        f"{result.recorded_s:.0f} s recorded, {size / 1e6:.0f} MB"
    )
    print(f"wall time: {wall:.1f} s ({args.minutes * 60 / wall:.1f}x real time); target <= 180 s for 20 min")
    print(f"images in file: {images} of {expected} ticks; dropped: {dropped}")
    print(
        f"per tick: demotape {per_tick * 1e3:.2f} ms vs bare render+jpeg+mcap {bare * 1e3:.2f} ms "
        f"(ratio {per_tick / bare:.2f})"
    )


if __name__ == "__main__":
    main()
