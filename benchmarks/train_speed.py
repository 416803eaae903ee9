"""Benchmark: one training epoch on a ~2700-image shard at 224 px and at a reduced CPU size.

Targets (issue #4): the loop is not input-bound (time waiting for data < 10% of step time on CPU at 224);
report the epoch time at 224 and at the reduced size. The baseline is a bare torch forward/backward/step
loop on random tensors of the same shapes (no data loading), timed over a few steps in the same run: the
ratio epoch time / (bare step time x steps) is the whole overhead of demotape's loop.

    python benchmarks/train_speed.py [--inputs SESSION.mcap ...] [--images 2700] [--sizes 224,96]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch
from _common import sessions, shard_of_about

from demotape.trainer import ModelConfig, TrainConfig, TwistNet, train


def bare_step_seconds(image_size: int, batch: int, steps: int = 4) -> float:
    torch.manual_seed(0)
    model = TwistNet(ModelConfig(image_size=image_size)).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    x, y = torch.randn(batch, 3, image_size, image_size), torch.randn(batch, 6)
    times = []
    for k in range(steps + 1):
        start = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        torch.nn.functional.mse_loss(model(x), y).backward()
        opt.step()
        if k:  # the first step pays one-off allocation
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", nargs="*", type=Path)
    parser.add_argument("--images", type=int, default=2700)
    parser.add_argument("--sizes", default="224,96")
    parser.add_argument("--batch-size", type=int, default=32)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = sessions(args.inputs, Path(tmp) / "rec")
        shard, fps = shard_of_about(paths, Path(tmp), args.images, val_fraction=0.1)
        print(f"shard: {shard.images} images ({shard.train_images} train) at --fps {fps:.2f}")
        for size in (int(s) for s in args.sizes.split(",")):
            config = TrainConfig(
                shard.path, Path(tmp) / f"run{size}", epochs=1, image_size=size, batch_size=args.batch_size
            )
            result = train(config, say=lambda line: None)
            row = result.metrics[0]
            steps = row["images"] // args.batch_size
            bare = bare_step_seconds(size, args.batch_size) * steps
            print(
                f"{size} px: epoch {row['epoch_seconds']:.1f} s for {int(row['images'])} images "
                f"({row['images'] / row['epoch_seconds']:.1f} images/s); data wait "
                f"{100 * row['data_wait_fraction']:.1f}% of step time (target < 10%); "
                f"bare compute {bare:.1f} s, ratio {row['epoch_seconds'] / bare:.2f}"
            )


if __name__ == "__main__":
    main()
