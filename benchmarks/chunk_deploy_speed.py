"""Benchmark: the deploy tick with the chunk policy (#47) under both executions against the regressor's, in one
scene (the push task: the wrist and scene cameras, the wrench, 500 Hz physics) and one run.

Each policy runs `--trials` closed-loop trials of `--seconds` session seconds from the push task's first start
pose through `run_trial` (render, the JPEG round trip of both cameras, the policy, IK, physics, recording); a tick's
cost is the wall time between two recorded ticks, the median over every tick of its trials. The chunk policy is
the fast recipe's size (two cameras at 96 px through one half-width ResNet-18 trunk, K = 20, the state and 8 ticks
of wrench); the regressor the fast recipe's too (96 px, half width, stride 16). Random weights: latency does not
depend on them. The ratios say what the chunk policy costs a tick over the regressor: temporal ensembling asks it
every tick, open-loop once every `--open-loop-steps`.

The CPU may be shared with other work: read the ratios of one run, not absolute times across runs.

    python benchmarks/chunk_deploy_speed.py [--seconds 3] [--trials 2] [--open-loop-steps 10]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ as a package

from demotape.lab import DeployConfig, load_poses, run_trial
from demotape.robot import load_task
from demotape.trainer import ChunkModelConfig, ChunkNet, ModelConfig, Policy, TwistNet
from demotape.trainer.checkpoint import save as save_checkpoint

STATS = {"twist_mean": [0.0] * 6, "twist_std": [0.02] * 3 + [0.1] * 3}


def _checkpoints(tmp: Path) -> dict[str, Path]:
    task = {"spec": load_task("push").to_dict()}  # trained on push: deploy runs it there
    chunk = ChunkModelConfig(("wrist", "scene"), chunk=20, state_dim=9, wrench_history=8)
    net = ChunkNet(chunk)
    net.set_input_stats([0.0] * 9, [1.0] * 9, [0.0] * 6, [1.0] * 6)
    paths = {"chunk": tmp / "chunk.pt", "regressor": tmp / "regressor.pt"}
    save_checkpoint(paths["chunk"], {"model": chunk.to_dict(), "policy": "chunk", "image_size": 96, "task": task,
                                     **STATS, "state_dict": net.state_dict()})  # fmt: skip
    regressor = ModelConfig(image_size=96, base_width=32, output_stride=16)
    save_checkpoint(paths["regressor"], {"model": regressor.to_dict(), "image_size": 96, "task": task, **STATS,
                                         "state_dict": TwistNet(regressor).state_dict()})  # fmt: skip
    return paths


def _ticks(config: DeployConfig, policy: Any, trials: int) -> tuple[list[float], int]:
    """Every tick's wall time [s] over `trials` trials, and the ticks they ran."""
    pose = load_poses(None, load_task("push"))[0]
    gaps: list[float] = []
    steps = 0
    for trial in range(trials):
        stamps: list[float] = []

        def seen(tick: Any, jpeg: bytes | None, stamps: list[float] = stamps) -> None:
            stamps.append(time.perf_counter())

        result = run_trial(config, policy, pose, trial, observer=seen)
        gaps += list(np.diff(stamps))
        steps += result.steps
    return gaps, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=3.0, help="session seconds per trial")
    parser.add_argument("--trials", type=int, default=2)
    parser.add_argument("--open-loop-steps", type=int, default=10)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = _checkpoints(Path(tmp))
        runs = {
            "regressor": (paths["regressor"], {}),
            "chunk ensemble": (paths["chunk"], {"chunk_execution": "ensemble"}),
            f"chunk open-loop {args.open_loop_steps}": (
                paths["chunk"],
                {"chunk_execution": "open-loop", "open_loop_steps": args.open_loop_steps},
            ),
        }
        medians = {}
        for name, (path, fields) in runs.items():
            policy = Policy.load(path, runtime="onnxruntime")
            config = DeployConfig(path, Path(tmp) / name.replace(" ", "-"), timeout_s=args.seconds, stall_s=None,
                                  **fields)  # fmt: skip
            gaps, steps = _ticks(config, policy, args.trials)
            medians[name] = float(np.median(gaps))
            print(f"{name}: median tick {medians[name] * 1e3:.1f} ms (p90 {np.percentile(gaps, 90) * 1e3:.1f} ms) "
                  f"over {steps} ticks, {1 / medians[name]:.1f} Hz")  # fmt: skip
        base = medians["regressor"]
        for name, median in medians.items():
            print(f"ratio {name} / regressor: {median / base:.2f}")


if __name__ == "__main__":
    main()
