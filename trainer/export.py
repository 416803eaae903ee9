"""`demotape export`: a checkpoint to ONNX or TorchScript, checked against the torch model on random inputs."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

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


def export_onnx(checkpoint: str | Path, out: str | Path, force: bool = False) -> ExportReport:
    """Writes the policy as ONNX: input `image` (Bx3xSxS float32, ImageNet-normalised RGB; and `down`, Bx3,
    which way is down in the end-effector frame, for a policy that takes it), output `twist` (Bx6, physical
    units; for a policy with a gripper output `action`, Bx7: the twist, then the gripper command in [0, 1]); the
    image size and what the input and output are go in the model's metadata.

    Raises:
        TrainerError: an unreadable checkpoint, an output that exists (without force) or has no directory, or
            an export that differs from torch beyond 1e-4.
    """
    out = check_output(out, force)
    policy = Policy.load(checkpoint, runtime="torch")  # the torch model is what is exported and checked against
    x = _inputs(policy)
    tmp = out.with_name(out.name + ".tmp")
    try:
        import onnx
        import onnxruntime
    except ImportError:
        raise TrainerError("ONNX export needs onnx and onnxruntime: pip install onnx onnxruntime") from None
    try:
        diff = _write_onnx(policy, x, tmp, onnx, onnxruntime)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if not diff <= TOLERANCE:
        tmp.unlink(missing_ok=True)
        raise TrainerError(f"ONNX output differs from torch by {diff:.2e} (> {TOLERANCE}); nothing written")
    os.replace(tmp, out)
    return ExportReport(out, "onnx", diff)


def _write_onnx(policy: Policy, x: tuple[torch.Tensor, ...], tmp: Path, onnx: Any, onnxruntime: Any) -> float:
    """Writes the ONNX model with its metadata to `tmp`; returns its largest difference from torch."""
    names, output = ["image", "down"][: len(x)], policy.output_name
    torch.onnx.export(
        policy.model,
        x,
        str(tmp),
        input_names=names,
        output_names=[output],
        dynamic_axes={**{name: {0: "batch"} for name in names}, output: {0: "batch"}},
        opset_version=17,
        dynamo=False,
    )
    model = onnx.load(str(tmp))
    meta = {
        "demotape.image_size": str(policy.image_size),
        "demotape.input": "RGB, ImageNet mean/std"
        + ("; down: which way is down in the end-effector frame (unit 3-vector)" if policy.needs_down else ""),
        "demotape.output": "twist vx vy vz wx wy wz, end-effector frame, m/s rad/s"
        + ("; then gripper: the gripper command, 0 open .. 1 closed" if policy.has_gripper else ""),
        "demotape.checkpoint": json.dumps({k: policy.meta.get(k) for k in ("shard", "epoch", "val_loss")}),
    }
    for key, value in meta.items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(tmp))
    session = onnxruntime.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
    got = session.run([output], {name: t.numpy() for name, t in zip(names, x, strict=True)})[0]
    with torch.inference_mode():
        want = policy.model(*x).numpy()
    return float(np.max(np.abs(got - want)))


def export_torchscript(checkpoint: str | Path, out: str | Path, force: bool = False) -> ExportReport:
    """Writes the policy as TorchScript (same input and output as the ONNX export)."""
    out = check_output(out, force)
    policy = Policy.load(checkpoint, runtime="torch")  # the torch model is what is exported and checked against
    x = _inputs(policy)
    with torch.inference_mode():
        traced = torch.jit.trace(policy.model, x)
        diff = float((traced(*x) - policy.model(*x)).abs().max())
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
