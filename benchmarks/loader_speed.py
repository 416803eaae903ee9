"""Benchmark: the shard loader's images/s vs a bare cv2.imdecode + resize loop on the same shard.

Target (issue #3): the loader (2 worker processes, batch 32) delivers >= 0.8x the images/s of the bare
loop run on 2 processes too; the single-process bare loop is printed as well. The loader is measured both
yielding uint8 batches (the same work as the bare loop: decode + resize) and ImageNet-normalised float32
batches (normalisation in the consumer process, which on a 2-core machine competes with the workers).

    python benchmarks/loader_speed.py [--shard DIR | --inputs SESSION.mcap ...] [--image-size 224]
"""

from __future__ import annotations

import argparse
import multiprocessing
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from _common import sessions

from demotape.dataset import Shard, ShardDataset, SliceConfig, make_loader, slice_sessions

SIZE = 224


def _decode_resize(jpegs: list[bytes]) -> int:
    for jpeg in jpegs:
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        cv2.resize(image, (SIZE, SIZE), interpolation=cv2.INTER_AREA)
    return len(jpegs)


def bare_rate(jpegs: list[bytes], processes: int) -> float:
    start = time.perf_counter()
    if processes == 1:
        _decode_resize(jpegs)
    else:
        with multiprocessing.get_context("fork").Pool(processes) as pool:
            pool.map(_decode_resize, [jpegs[i::processes] for i in range(processes)])
    return len(jpegs) / (time.perf_counter() - start)


def loader_rate(shard: Path, image_size: int, normalize: bool, backend: str = "process") -> float:
    ds = ShardDataset(shard, "all", image_size=image_size)
    loader = make_loader(ds, batch_size=32, workers=2, shuffle=True, normalize=normalize, backend=backend)  # type: ignore[arg-type]
    next(iter(loader))  # worker start-up is a one-off cost, not throughput
    start = time.perf_counter()
    n = sum(len(x) for x, _ in loader)
    return n / (time.perf_counter() - start)


def main() -> None:
    global SIZE
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shard", type=Path)
    parser.add_argument("--inputs", nargs="*", type=Path)
    parser.add_argument("--image-size", type=int, default=224)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    SIZE = args.image_size
    with tempfile.TemporaryDirectory() as tmp:
        shard = args.shard
        if shard is None:
            paths = sessions(args.inputs, Path(tmp) / "rec")
            (summary,) = slice_sessions(SliceConfig(tuple(paths), Path(tmp), (16.0,)), warn=lambda line: None)
            shard = summary.path
        jpegs = Shard(shard).table(["image"]).column("image").to_pylist()
        rates = {
            "bare, 1 process": [bare_rate(jpegs, 1) for _ in range(args.repeats)],
            "bare, 2 processes": [bare_rate(jpegs, 2) for _ in range(args.repeats)],
            "loader, 2 workers, uint8": [loader_rate(shard, args.image_size, False) for _ in range(args.repeats)],
            "loader, 2 workers, normalised float32": [
                loader_rate(shard, args.image_size, True) for _ in range(args.repeats)
            ],
            "loader, 2 threads, uint8": [
                loader_rate(shard, args.image_size, False, "thread") for _ in range(args.repeats)
            ],
            "loader, 2 threads, normalised float32": [
                loader_rate(shard, args.image_size, True, "thread") for _ in range(args.repeats)
            ],
        }
    med = {k: float(np.median(v)) for k, v in rates.items()}
    print(f"shard: {len(jpegs)} images, decoded and resized to {args.image_size} px")
    for name, rate in med.items():
        print(f"  {name}: {rate:.0f} images/s")
    for kind in ("workers, uint8", "workers, normalised float32", "threads, uint8", "threads, normalised float32"):
        rate = med[f"loader, 2 {kind}"]
        print(
            f"ratio loader ({kind}) / bare: {rate / med['bare, 2 processes']:.2f} vs 2 processes "
            f"(target >= 0.8), {rate / med['bare, 1 process']:.2f} vs 1 process"
        )


if __name__ == "__main__":
    main()
