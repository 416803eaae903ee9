"""Benchmark: CPU inference of the TwistNet (ResNet-18 variant) at 224x224, batch 1, 2 threads.

Target (issues #4, #11): <= 15 ms per frame through the default API. Each variant's median latency is printed
with its ratio to the eager float32 baseline measured in the same run: inference_mode, channels_last,
BatchNorm folded into the convolutions, ONNX Runtime, and `Policy.load(path)` with its defaults called on a
224 x 224 uint8 camera frame (what a user gets: resize, normalisation and the runtime it picks), and the same
for an ensemble of two runs (`demotape ensemble`: one forward pass per member, about twice the cost).

    python benchmarks/infer_speed.py [--image-size 224] [--threads 2] [--iterations 100]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from demotape.trainer import ModelConfig, PhysicalTwistNet, Policy, TwistNet, make_ensemble
from demotape.trainer.checkpoint import save as save_checkpoint
from demotape.trainer.optimize import fuse_batchnorm


def latencies_ms(variants: dict[str, Callable[[], object]], iterations: int, rounds: int = 5) -> dict[str, float]:
    """Median latency of each variant over `rounds` rounds, each running every variant for a block of calls
    in turn: the shared machine's slow and fast spells fall on every variant alike. Calls are not
    interleaved one by one: ONNX Runtime's worker threads spin after a run and would tax the next
    variant's call."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, fn in variants.items():
            for _ in range(5):  # warm the variant's caches and thread pool after the others ran
                fn()
            for _ in range(max(1, iterations // rounds)):
                start = time.perf_counter()
                fn()
                times[name].append((time.perf_counter() - start) * 1e3)
    return {name: statistics.median(ts) for name, ts in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image-size", type=int, default=224)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=100)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = PhysicalTwistNet(TwistNet(ModelConfig(image_size=args.image_size)), [0.0] * 6, [1.0] * 6).eval()
    x = torch.randn(1, 3, args.image_size, args.image_size)
    fused = fuse_batchnorm(model)
    fused_cl = fuse_batchnorm(model).to(memory_format=torch.channels_last)
    x_cl = x.contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        reference = model(x)
        assert torch.allclose(fused(x), reference, atol=1e-4), "BN folding changed the output"

    def eager() -> object:
        with torch.no_grad():
            return model(x)

    def inference_mode() -> object:
        with torch.inference_mode():
            return model(x)

    def channels_last() -> object:
        with torch.inference_mode():
            return fused_cl(x_cl)

    def folded() -> object:
        with torch.inference_mode():
            return fused(x)

    variants: dict[str, Callable[[], object]] = {
        "eager (no_grad)": eager,
        "inference_mode": inference_mode,
        "BN folded + inference_mode": folded,
        "BN folded + channels_last": channels_last,
    }
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.onnx"
        torch.onnx.export(
            fused, (x,), str(path), input_names=["image"], output_names=["twist"], opset_version=17, dynamo=False
        )
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = args.threads
        options.inter_op_num_threads = 1
        session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        feed = {"image": x.numpy()}
        np.testing.assert_allclose(session.run(None, feed)[0], reference.numpy(), atol=1e-4)
        variants["ONNX Runtime (BN folded)"] = lambda: session.run(None, feed)
        checkpoint = Path(tmp) / "model.pt"
        payload = {"model": ModelConfig(image_size=args.image_size).to_dict(), "state_dict": model.net.state_dict()}
        save_checkpoint(checkpoint, {**payload, "twist_mean": [0.0] * 6, "twist_std": [1.0] * 6})
        policy = Policy.load(checkpoint)
        frame = np.random.default_rng(0).integers(0, 255, (224, 224, 3), dtype=np.uint8)
        np.testing.assert_allclose(policy(frame), policy.batch([frame])[0], atol=1e-4)
        variants[f"Policy.load defaults ({policy.runtime})"] = lambda: policy(frame)
        torch.manual_seed(1)  # a second run's weights: a 2-member ensemble (`demotape ensemble`)
        other = Path(tmp) / "other.pt"
        second = TwistNet(ModelConfig(image_size=args.image_size)).eval()
        save_checkpoint(
            other, {**payload, "state_dict": second.state_dict(), "twist_mean": [0.0] * 6, "twist_std": [1.0] * 6}
        )
        pair = Policy.load(make_ensemble([checkpoint, other], Path(tmp) / "ensemble.pt"))
        variants[f"Policy.load, 2-member ensemble ({pair.runtime})"] = lambda: pair(frame)
        results = latencies_ms(variants, args.iterations)
    base = results["eager (no_grad)"]
    print(f"TwistNet resnet18 at {args.image_size} px, batch 1, {args.threads} threads, median of {args.iterations}:")
    for name, ms in results.items():
        print(f"  {name:46s} {ms:6.2f} ms  (ratio to eager {ms / base:.2f})")
    best = min(results, key=results.__getitem__)
    default = next(name for name in results if name.startswith("Policy.load"))
    print(f"best: {best} at {results[best]:.2f} ms; the default API {results[default]:.2f} ms (target <= 15 ms)")


if __name__ == "__main__":
    main()
