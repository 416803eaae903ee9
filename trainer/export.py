"""`demotape export`: a checkpoint to ONNX or TorchScript, checked against the torch model on random inputs."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from .checkpoint import check_output
from .errors import TrainerError
from .policy import Policy

TOLERANCE = 1e-4


class ExportReport(NamedTuple):
    """What was written and how closely it matches the torch model (max |difference| [m/s or rad/s])."""

    path: Path
    format: str
    max_abs_diff: float


def _inputs(policy: Policy, n: int = 4, seed: int = 0) -> tuple[torch.Tensor, ...]:
    """Random model inputs: images, and unit down vectors where the policy takes them."""
    g = torch.Generator().manual_seed(seed)
    images = torch.randn((n, 3, policy.image_size, policy.image_size), generator=g)
    if not policy.needs_down:
        return (images,)
    down = torch.randn((n, 3), generator=g)
    return images, down / down.norm(dim=1, keepdim=True)


def _graph(policy: Policy) -> tuple[nn.Module, tuple[torch.Tensor, ...], list[str]]:
    """What an export traces: the policy's torch module on its named inputs, and example inputs. A chunk policy's
    takes one image per camera (`image_NAME`, B x 3 x S x S ImageNet-normalised), `state` and `wrench` where it
    reads them (`_chunk_feeds.feed_names`); the regressor's `image` and, where it takes it, `down`."""
    from ._chunk_feeds import NamedFeeds, example_feeds, feed_names
    from .policy import ChunkPolicy

    if isinstance(policy, ChunkPolicy):
        module = NamedFeeds(policy.model, policy.config, uint8=False).eval()
        return module, example_feeds(policy.config, 4, uint8=False), feed_names(policy.config)
    x = _inputs(policy)
    return policy.model, x, ["image", "down"][: len(x)]


def _meta(policy: Policy) -> dict[str, str]:
    """What the exported file's metadata says its inputs and output are."""
    from .policy import ChunkPolicy

    grip = "; then gripper: the gripper command, 0 open .. 1 closed" if policy.has_gripper else ""
    checkpoint = json.dumps({k: policy.meta.get(k) for k in ("shard", "epoch", "val_loss")})
    if isinstance(policy, ChunkPolicy):
        config = policy.config
        inputs = "image_NAME per camera: RGB, ImageNet mean/std"
        if config.state_dim:
            inputs += "; state: x y z [m] in the base frame, then the flange rotation's first two columns"
            inputs += ", then the gripper opening [m]" if config.state_dim > 9 else ""
        if config.wrench_history:
            inputs += (
                f"; wrench: the last {config.wrench_history} ticks, oldest first, fx fy fz [N] tx ty tz [N m], tool0"
            )
        return {
            "demotape.policy": "chunk",
            "demotape.image_size": str(policy.image_size),
            "demotape.cameras": ",".join(config.cameras),
            "demotape.chunk": str(config.chunk),
            "demotape.input": inputs,
            "demotape.output": "action: B x K x (twist vx vy vz wx wy wz, end-effector frame, m/s rad/s" + grip + ")",
            "demotape.checkpoint": checkpoint,
        }
    return {
        "demotape.image_size": str(policy.image_size),
        "demotape.input": "RGB, ImageNet mean/std"
        + ("; down: which way is down in the end-effector frame (unit 3-vector)" if policy.needs_down else ""),
        "demotape.output": "twist vx vy vz wx wy wz, end-effector frame, m/s rad/s" + grip,
        "demotape.checkpoint": checkpoint,
    }


def export_onnx(checkpoint: str | Path, out: str | Path, force: bool = False) -> ExportReport:
    """Writes the policy as ONNX: input `image` (Bx3xSxS float32, ImageNet-normalised RGB; and `down`, Bx3,
    which way is down in the end-effector frame, for a policy that takes it), output `twist` (Bx6, physical
    units; for a policy with a gripper output `action`, Bx7: the twist, then the gripper command in [0, 1]); the
    image size and what the input and output are go in the model's metadata. A chunk policy's has one input per
    camera (`image_NAME`, as `image`), `state` (B x D_s: x, y, z [m], the flange rotation's first two columns, the
    gripper opening [m] where it reads one; `demotape.dataset.chunk_state`) and `wrench` (B x H x 6 [N, N m],
    oldest first) where it reads them, and the output `action`, B x K x 6 (B x K x 7 with the gripper command).

    Raises:
        TrainerError: an unreadable checkpoint, an output that exists (without force) or has no directory, or
            an export that differs from torch beyond 1e-4.
    """
    out = check_output(out, force)
    policy = Policy.load(checkpoint, runtime="torch")  # the torch model is what is exported and checked against
    tmp = out.with_name(out.name + ".tmp")
    try:
        import onnx
        import onnxruntime
    except ImportError:
        raise TrainerError("ONNX export needs onnx and onnxruntime: pip install onnx onnxruntime") from None
    try:
        diff = _write_onnx(policy, tmp, onnx, onnxruntime)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if not diff <= TOLERANCE:
        tmp.unlink(missing_ok=True)
        raise TrainerError(f"ONNX output differs from torch by {diff:.2e} (> {TOLERANCE}); nothing written")
    os.replace(tmp, out)
    return ExportReport(out, "onnx", diff)


def _write_onnx(policy: Policy, tmp: Path, onnx: Any, onnxruntime: Any) -> float:
    """Writes the ONNX model with its metadata to `tmp`; returns its largest difference from torch."""
    module, x, names = _graph(policy)
    output = policy.output_name
    torch.onnx.export(
        module,
        x,
        str(tmp),
        input_names=names,
        output_names=[output],
        dynamic_axes={**{name: {0: "batch"} for name in names}, output: {0: "batch"}},
        opset_version=17,
        dynamo=False,
    )
    model = onnx.load(str(tmp))
    for key, value in _meta(policy).items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(tmp))
    session = onnxruntime.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
    got = session.run([output], {name: t.numpy() for name, t in zip(names, x, strict=True)})[0]
    with torch.inference_mode():
        want = module(*x).numpy()
    return float(np.max(np.abs(got - want)))


def export_torchscript(checkpoint: str | Path, out: str | Path, force: bool = False) -> ExportReport:
    """Writes the policy as TorchScript (same input and output as the ONNX export)."""
    out = check_output(out, force)
    policy = Policy.load(checkpoint, runtime="torch")  # the torch model is what is exported and checked against
    module, x, _ = _graph(policy)
    with torch.inference_mode():
        traced = torch.jit.trace(module, x)
        diff = float((traced(*x) - module(*x)).abs().max())
    if not diff <= TOLERANCE:
        raise TrainerError(f"TorchScript output differs from torch by {diff:.2e} (> {TOLERANCE}); nothing written")
    tmp = out.with_name(out.name + ".tmp")
    try:
        traced.save(str(tmp))
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, out)
    return ExportReport(out, "torchscript", diff)
