"""Benchmark: `deploy --workers 2` against one process, 18 trials, trials per second.

The policy is the fast preset's architecture (96 px, ResNet-18 width 32, layer4 dilated) with random
weights, or `--policy`; a random policy never reaches the goal, so every trial runs its whole `--timeout`
and every run does the same work. Each worker gets its share of the cores for inference (one trial task
per trial, player/_trials.py, on the process pool of player/_executor.py), so the workers do not
oversubscribe them. With `--ray` the same trials also run as Ray tasks (1 core, 1 thread each) on a Ray
instance of `--workers` cores started for it (its start is not counted). The baseline is the same 18 trials
in one process, in the same run; `--repeats` runs of each, medians.

    python benchmarks/deploy_workers.py [--policy RUN/last.pt] [--timeout 5] [--workers 2] [--ray] [--repeats 1]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from demotape.lab import DeployConfig, ExecutorConfig, deploy
from demotape.trainer import RECIPES, ModelConfig, TwistNet
from demotape.trainer import checkpoint as ckpt


def random_policy(path: Path) -> Path:
    p = RECIPES["fast"]
    model = ModelConfig(image_size=p.image_size, base_width=p.base_width, output_stride=p.output_stride)
    payload = {"model": model.to_dict(), "state_dict": TwistNet(model).state_dict(), "epoch": 0, "shard": None}
    ckpt.save(path, {**payload, "twist_mean": [0.0] * 6, "twist_std": [0.01] * 6})
    return path


def trials_per_second(config: DeployConfig, executor: ExecutorConfig | None, repeats: int) -> tuple[float, Any]:
    """Median trials/s of `repeats` deployments (a fresh folder each) and the last report."""
    rates, report = [], None
    for k in range(repeats):
        start = time.perf_counter()
        report = deploy(replace(config, out_dir=config.out_dir / str(k)), executor=executor)
        rates.append(report["overall"]["trials"] / (time.perf_counter() - start))
    return statistics.median(rates), report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", type=Path)
    parser.add_argument("--timeout", type=float, default=5.0, help="session seconds per trial (default: 5)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--ray", action="store_true", help="also run the trials as Ray tasks")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        policy = args.policy or random_policy(Path(tmp) / "model.pt")
        runs: dict[str, tuple[int, ExecutorConfig | None]] = {"1 process": (1, None)}
        runs[f"{args.workers} workers"] = (args.workers, None)
        if args.ray:
            import ray

            ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
            runs[f"ray, {args.workers} cores"] = (args.workers, ExecutorConfig("ray"))
        rates, steps = {}, {}
        for name, (workers, executor) in runs.items():
            config = DeployConfig(policy, Path(tmp) / name, timeout_s=args.timeout, workers=workers)
            rates[name], report = trials_per_second(config, executor, args.repeats)
            steps[name] = [t["steps"] for t in report["trials"]]
        if args.ray:
            ray.shutdown()
    base = rates["1 process"]
    same = all(s == steps["1 process"] for s in steps.values())
    print(
        f"18 trials of {args.timeout:g} s, median of {args.repeats}: "
        + ", ".join(f"{name} {rate:.2f} trials/s ({rate / base:.2f}x)" for name, rate in rates.items())
        + f"; same trials: {same}"
    )


if __name__ == "__main__":
    main()
