"""Benchmark: the chunk policy (#47) at deployment size against its baselines, measured in the same run.

Inference (target: <= 15 ms per tick on 2 threads for the multi-camera policy): two cameras at 96 px after a
resize from 224 x 224 frames, K = 20, the state and 8 ticks of wrench, the fast recipe's trunk (half-width
ResNet-18, layer4 dilated); `Policy.load(...).act(PolicyInput)` in ONNX Runtime and in torch, eager torch on
ready tensors, and bare ONNX Runtime on the same graph (the ratio's baseline: what the API adds is the resize,
the state and the feeds); the same with one trunk per camera; the regressor's `policy(image)` at the fast
recipe's size beside it. Random weights: latency does not depend on them.

Training (target: at most 2x the regressor's time on the same shard, peak RSS under 3 GB): images/s of the
regressor and of the chunk policy on one synthetic two-camera shard with the wrench and a gripper (224 px frames,
tests/trainer/_chunk_shard.py), the same recipe settings, each in a process of its own (its peak RSS).

    python benchmarks/chunk_policy_speed.py [--threads 2] [--iterations 60] [--epochs 3] [--frames 432]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ and benchmarks/ as packages

from benchmarks.infer_speed import latencies_ms
from demotape.trainer import ChunkModelConfig, ChunkNet, ModelConfig, Policy, PolicyInput, TwistNet
from demotape.trainer.checkpoint import save as save_checkpoint

STATS = {"twist_mean": [0.0] * 6, "twist_std": [0.05] * 3 + [0.2] * 3}


def _chunk_checkpoint(path: Path, shared: bool) -> Path:
    config = ChunkModelConfig(("wrist", "scene"), chunk=20, state_dim=10, wrench_history=8, gripper=True,
                              shared_trunk=shared)  # fmt: skip
    net = ChunkNet(config)
    net.set_input_stats([0.0] * 10, [1.0] * 10, [0.0] * 6, [1.0] * 6)
    payload = {"model": config.to_dict(), "policy": "chunk", "image_size": 96, **STATS, "state_dict": net.state_dict()}
    save_checkpoint(path, payload)
    return path


def _regressor_checkpoint(path: Path) -> Path:
    config = ModelConfig(image_size=96, base_width=32, output_stride=16, gripper=True)
    payload = {"model": config.to_dict(), "image_size": 96, **STATS, "state_dict": TwistNet(config).state_dict()}
    save_checkpoint(path, payload)
    return path


def inference(threads: int, iterations: int) -> None:
    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    frames = {c: rng.integers(0, 256, (224, 224, 3), dtype=np.uint8) for c in ("wrist", "scene")}
    tick = PolicyInput(frames, (0.45, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0), 0.05, rng.normal(size=(8, 6)))
    with tempfile.TemporaryDirectory() as tmp:
        shared, split = (_chunk_checkpoint(Path(tmp) / f"{n}.pt", n == "shared") for n in ("shared", "split"))
        regressor = _regressor_checkpoint(Path(tmp) / "regressor.pt")
        ort, ort_split = Policy.load(shared), Policy.load(split)
        eager, fused = Policy.load(shared, runtime="torch"), Policy.load(split, runtime="torch")
        twist = Policy.load(regressor)
        assert ort.runtime == "onnxruntime", "onnxruntime is not installed"
        names = [i.name for i in ort._session.get_inputs()]
        small = {c: np.ascontiguousarray(f[::2, ::2][:96, :96]) for c, f in frames.items()}  # any 96-px bytes
        feeds = dict(zip(names, [small["wrist"][None], small["scene"][None], np.zeros((1, 10), np.float32),
                                 np.zeros((1, 8, 6), np.float32)], strict=True))  # fmt: skip
        x = (torch.randn(1, 2, 3, 96, 96), torch.zeros(1, 10), torch.zeros(1, 8, 6))

        def eager_forward() -> object:
            with torch.inference_mode():
                return eager.model(*x)

        variants = {
            "bare onnxruntime, same graph (baseline)": lambda: ort._session.run(["action"], feeds),
            "Policy.act, onnxruntime (default)": lambda: ort.act(tick),
            "Policy.act, torch (BN folded)": lambda: eager.act(tick),
            "eager torch forward, ready tensors": eager_forward,
            "Policy.act, onnxruntime, a trunk per camera": lambda: ort_split.act(tick),
            "Policy.act, torch, a trunk per camera": lambda: fused.act(tick),
            "regressor policy(image), onnxruntime, 1 camera": lambda: twist(frames["wrist"]),
        }
        ms = latencies_ms(variants, iterations)
    base = ms["bare onnxruntime, same graph (baseline)"]
    print(f"\ninference, {threads} threads, fp32, batch 1, 2 cameras 224 -> 96 px, K = 20 (median of {iterations}):")
    for name, value in ms.items():
        print(f"  {name:50s} {value:7.2f} ms   x{value / base:.2f}")


def train_one(policy: str, shard: Path, out: Path, epochs: int, precision: str) -> None:
    """One training run in this process; prints its images/s and peak RSS as JSON (the parent reads it)."""
    from demotape.trainer import RECIPES, train

    torch.set_num_threads(2)
    changes = dict(epochs=epochs, precision=precision, workers=2, seed=0)
    if policy == "chunk":
        config = RECIPES["chunk"].train_config(shard, out, **changes)
    else:  # the fast recipe without the views the chunk policy cannot use, so both see the same rows
        config = RECIPES["fast"].train_config(shard, out, rotate90=False, mirror=False, **changes)
    result = train(config, say=lambda line: None)
    later = result.metrics[1:] or result.metrics  # the first epoch decodes every image into the cache
    seconds = sum(m["epoch_seconds"] for m in later)
    images = sum(m["images"] for m in later)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"images_per_s": images / seconds, "epoch_s": seconds / len(later), "peak_rss_mb": rss,
                      "precision": config.precision if precision != "auto" else "auto"}))  # fmt: skip


def training(epochs: int, frames: int, precision: str) -> None:
    from demotape.dataset import Shard, SliceConfig, slice_sessions
    from tests.trainer._chunk_shard import write_chunk_session

    with tempfile.TemporaryDirectory() as tmp:
        session = write_chunk_session(Path(tmp) / "chunk.mcap", frames=frames, size=224)
        config = SliceConfig((session,), Path(tmp), (10.0,), name="bench", val_fraction=0.25)
        (summary,) = slice_sessions(config, warn=lambda line: None)
        rows = Shard(summary.path).meta.frames_train
        got = {}
        for policy in ("regressor", "chunk"):
            cmd = [sys.executable, __file__, "--train-one", policy, str(summary.path), str(Path(tmp) / policy),
                   "--epochs", str(epochs), "--precision", precision]  # fmt: skip
            got[policy] = json.loads(
                subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1]
            )
    print(f"\ntraining, 2 threads, {rows} training rows at 96 px, images cached, precision {precision} "
          f"(epochs 2..{epochs}):")  # fmt: skip
    for policy, r in got.items():
        ratio = got["regressor"]["images_per_s"] / r["images_per_s"]
        print(f"  {policy:10s} {r['images_per_s']:7.1f} images/s  {r['epoch_s']:6.2f} s/epoch  time x{ratio:.2f}  "
              f"peak RSS {r['peak_rss_mb']:.0f} MB")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--frames", type=int, default=432, help="session ticks (36 per demo)")
    parser.add_argument("--precision", default="auto", choices=("fp32", "bf16", "auto"))
    parser.add_argument("--skip-training", action="store_true")
    parser.add_argument("--skip-inference", action="store_true")
    parser.add_argument("--train-one", nargs=3, metavar=("POLICY", "SHARD", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.train_one:
        policy, shard, out = args.train_one
        train_one(policy, Path(shard), Path(out), args.epochs, args.precision)
        return
    if not args.skip_inference:
        inference(args.threads, args.iterations)
    if not args.skip_training:
        training(args.epochs, args.frames, args.precision)


if __name__ == "__main__":
    main()
