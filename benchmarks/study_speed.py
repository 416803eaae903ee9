"""Benchmark: where a `fast` study's time goes, and how close its training runs to the bare model.

Two parts:
1. the stage table of a study directory (`--study DIR`, from its stages.json): wall time per kind of stage
   and in all, per training seed (target, issue #11: <= 20 minutes a seed on a 2-core CPU);
2. training throughput: `demotape train` with the fast preset's settings for `--epochs` epochs on a shard
   (`--shard DIR`, or one sliced from a fresh 4-minute recording), against a bare forward + backward + AdamW
   loop of the same model in the same precision and memory format on random tensors, measured in the same
   run. The ratio is demotape's images/s over the bare loop's: 1.0 means the loop, loader and bookkeeping
   cost nothing.

    python benchmarks/study_speed.py [--study DIR] [--shard DIR] [--epochs 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import torch
from _common import sessions

from demotape.dataset import SliceConfig, slice_sessions
from demotape.lab import PRESETS
from demotape.lab._study_report import stage_table
from demotape.trainer import ModelConfig, Recipe, TwistNet, train
from demotape.trainer.train import native_bf16


def bare_images_per_second(p: Recipe, steps: int = 8) -> float:
    """Images/s of a bare training step of the recipe's model (random data, no loader)."""
    torch.manual_seed(0)
    config = ModelConfig(image_size=p.image_size, base_width=p.base_width, output_stride=p.output_stride)
    model = TwistNet(config).train()
    x, y = torch.randn(p.batch_size, 3, p.image_size, p.image_size), torch.randn(p.batch_size, 6)
    bf16 = p.precision == "bf16" or (p.precision == "auto" and native_bf16(torch.device("cpu")))
    if bf16:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    times = []
    for k in range(steps + 2):
        start = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            pred = model(x)
        torch.nn.functional.mse_loss(pred.float(), y).backward()
        opt.step()
        if k >= 2:  # the first steps pay one-off allocation and kernel selection
            times.append(time.perf_counter() - start)
    return p.batch_size / statistics.median(times)


def print_stages(study: Path) -> None:
    times = json.loads((study / "stages.json").read_text())
    print(f"stages of {study}:")
    print("\n".join(stage_table(times)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--study", type=Path, help="a study directory to print the stage table of")
    parser.add_argument("--shard", type=Path, help="a shard to train on (default: slice a fresh recording)")
    parser.add_argument("--epochs", type=int, default=3)
    args = parser.parse_args()
    if args.study:
        print_stages(args.study)
    p = PRESETS["fast"]
    with tempfile.TemporaryDirectory() as tmp:
        shard = args.shard
        if shard is None:
            (path,) = sessions(None, Path(tmp) / "rec", minutes=4.0)
            (summary,) = slice_sessions(SliceConfig((path,), Path(tmp) / "shards", (4.0,), fps=p.fps), warn=print)
            shard = summary.path
        config = p.train_config(shard, Path(tmp) / "run", epochs=args.epochs)
        rows = train(config, say=lambda line: None).metrics
    rates = [r["images"] / r["epoch_seconds"] for r in rows]
    bare = bare_images_per_second(p.recipe)
    later = statistics.median(rates[1:]) if len(rates) > 1 else rates[0]
    print(
        f"fast preset ({p.recipe.image_size} px, width {p.recipe.base_width}, stride {p.recipe.output_stride}, "
        f"{p.recipe.precision}): "
        f"train {rates[0]:.0f} images/s in epoch 1 (decoding), {later:.0f} images/s after (cached); "
        f"bare loop {bare:.0f} images/s; ratio {later / bare:.2f}"
    )


if __name__ == "__main__":
    main()
