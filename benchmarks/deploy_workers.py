"""Benchmark: `deploy --workers 2` against one process, 18 trials, trials per second.

The policy is the fast preset's architecture (96 px, ResNet-18 width 32, layer4 dilated) with random
weights, or `--policy`; a random policy never reaches the goal, so every trial runs its whole `--timeout`
and both runs do the same work. Each worker gets half the cores for inference (player/_trial_pool.py), so
the two do not oversubscribe them. The baseline is the same 18 trials in one process, in the same run.

    python benchmarks/deploy_workers.py [--policy RUN/last.pt] [--timeout 5] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from demotape.player import DeployConfig, deploy
from demotape.player.experiment import PRESETS
from demotape.trainer import ModelConfig, TwistNet
from demotape.trainer import checkpoint as ckpt


def random_policy(path: Path) -> Path:
    p = PRESETS["fast"]
    model = ModelConfig(image_size=p.image_size, base_width=p.base_width, output_stride=p.output_stride)
    payload = {"model": model.to_dict(), "state_dict": TwistNet(model).state_dict(), "epoch": 0, "shard": None}
    ckpt.save(path, {**payload, "twist_mean": [0.0] * 6, "twist_std": [0.01] * 6})
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", type=Path)
    parser.add_argument("--timeout", type=float, default=5.0, help="session seconds per trial (default: 5)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        policy = args.policy or random_policy(Path(tmp) / "model.pt")
        rates, reports = {}, {}
        for workers in (1, args.workers):
            config = DeployConfig(policy, Path(tmp) / f"w{workers}", timeout_s=args.timeout, workers=workers)
            start = time.perf_counter()
            reports[workers] = deploy(config)
            rates[workers] = reports[workers]["overall"]["trials"] / (time.perf_counter() - start)
    same = [t["steps"] for t in reports[1]["trials"]] == [t["steps"] for t in reports[args.workers]["trials"]]
    print(
        f"18 trials of {args.timeout:g} s: 1 process {rates[1]:.2f} trials/s, {args.workers} workers "
        f"{rates[args.workers]:.2f} trials/s, ratio {rates[args.workers] / rates[1]:.2f}; same trials: {same}"
    )


if __name__ == "__main__":
    main()
