"""Benchmark: the closed loop (render + policy + IK + recording) at the deployed image size.

Target (issue #6): >= 30 Hz on this 2-core CPU. The policy is a full-size TwistNet (ResNet-18 trunk) at the
given input size; its weights do not matter for speed. The baseline is the policy's bare inference alone
(ONNX Runtime, batch 1), in the same run: the ratio says what render, IK and recording add.

    python benchmarks/deploy_speed.py [--image-size 224] [--seconds 10]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from demotape.lab import DeployConfig, load_poses, run_trial
from demotape.trainer import ModelConfig, Policy, TwistNet
from demotape.trainer import checkpoint as ckpt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image-size", type=int, default=224)
    parser.add_argument("--seconds", type=float, default=10.0, help="session seconds of closed loop")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        model = ModelConfig(image_size=args.image_size)
        path = Path(tmp) / "model.pt"
        ckpt.save(
            path,
            {
                "model": model.to_dict(),
                "twist_mean": [0.0] * 6,
                "twist_std": [0.01] * 6,
                "state_dict": TwistNet(model).state_dict(),
                "epoch": 0,
                "shard": None,
            },
        )
        policy = Policy.load(path, runtime="onnxruntime")
        image = np.zeros((224, 224, 3), np.uint8)
        for _ in range(10):
            policy(image)
        start = time.perf_counter()
        for _ in range(100):
            policy(image)
        bare_hz = 100 / (time.perf_counter() - start)
        config = DeployConfig(path, Path(tmp), timeout_s=args.seconds)
        result = run_trial(config, policy, load_poses(None)[5], 0)
    print(
        f"closed loop at {args.image_size} px: {result.loop_hz:.1f} Hz over {result.steps} ticks "
        f"(target >= 30 Hz); policy alone {bare_hz:.1f} Hz; ratio {result.loop_hz / bare_hz:.2f}"
    )


if __name__ == "__main__":
    main()
