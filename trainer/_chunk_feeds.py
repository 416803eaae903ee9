"""A chunk policy's named inputs (docs/trainer.md, "The chunk policy"): the module that takes them as its ONNX
graph does, their names, example values, the trace, and a `PolicyInput` turned into them (`ChunkPolicy`,
`export_onnx`)."""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from demotape.dataset import IMAGENET_MEAN, IMAGENET_STD, chunk_state

from .config import ChunkModelConfig
from .errors import TrainerError
from .policy_input import PolicyInput


class NamedFeeds(nn.Module):
    """The chunk net on its named inputs, as ONNX sees them: one B x S x S x 3 uint8 RGB image per camera (the
    ImageNet normalisation inside the graph, as the regressor's `_Uint8Input`), then `state` (B x D_s) and
    `wrench` (B x H x 6) where the net reads them; `uint8` False takes B x 3 x S x S ImageNet-normalised floats
    instead (the exported file's images, as the regressor's export takes them)."""

    scale: torch.Tensor
    shift: torch.Tensor

    def __init__(self, net: nn.Module, config: ChunkModelConfig, uint8: bool) -> None:
        super().__init__()
        self.net, self.config, self.uint8 = net, config, uint8
        self.register_buffer("scale", torch.tensor(1.0 / (255.0 * IMAGENET_STD)).view(1, 3, 1, 1))
        self.register_buffer("shift", torch.tensor(-IMAGENET_MEAN / IMAGENET_STD).view(1, 3, 1, 1))

    def forward(self, *feeds: torch.Tensor) -> torch.Tensor:
        cameras = len(self.config.cameras)
        images = list(feeds[:cameras])
        if self.uint8:
            images = [im.permute(0, 3, 1, 2).float() * self.scale + self.shift for im in images]
        rest = list(feeds[cameras:])
        batch = images[0].shape[0]
        states = rest.pop(0) if self.config.state_dim else images[0].new_zeros(batch, 0)
        wrenches = rest.pop(0) if self.config.wrench_history else images[0].new_zeros(batch, 0, 6)
        return self.net(torch.stack(images, dim=1), states, wrenches)


def feed_names(config: ChunkModelConfig, prefix: str = "image_") -> list[str]:
    """The named inputs of a chunk policy's graph: `image_NAME` per camera, then `state` and `wrench` where read."""
    names = [prefix + c for c in config.cameras]
    return names + ["state"] * bool(config.state_dim) + ["wrench"] * bool(config.wrench_history)


def example_feeds(config: ChunkModelConfig, n: int, uint8: bool, seed: int = 0) -> tuple[torch.Tensor, ...]:
    """Inputs of the right shapes for tracing and checking an export: images, states about the unit ranges, and
    wrenches of a few newtons."""
    g = torch.Generator().manual_seed(seed)
    size = config.image_size
    if uint8:
        images = [torch.randint(0, 256, (n, size, size, 3), generator=g, dtype=torch.uint8) for _ in config.cameras]
    else:
        images = [torch.randn((n, 3, size, size), generator=g) for _ in config.cameras]
    rest = [torch.randn((n, config.state_dim), generator=g)] if config.state_dim else []
    rest += [3 * torch.randn((n, config.wrench_history, 6), generator=g)] if config.wrench_history else []
    return (*images, *rest)


def onnx_bytes(module: nn.Module, config: ChunkModelConfig, feeds: tuple[torch.Tensor, ...], names: list[str]) -> bytes:
    """`module` (a `NamedFeeds`) traced to ONNX, batch dimensions dynamic, the output `action` (B x K x A)."""
    buffer = io.BytesIO()
    torch.onnx.export(
        module.cpu(),
        feeds,
        buffer,  # type: ignore[arg-type]  # a file object is accepted too
        input_names=names,
        output_names=["action"],
        dynamic_axes={**{name: {0: "batch"} for name in names}, "action": {0: "batch"}},
        opset_version=17,
        dynamo=False,
    )
    return buffer.getvalue()


@dataclass(frozen=True)
class ChunkArrays:
    """A `PolicyInput` as a chunk net's input arrays, a batch of one."""

    images: npt.NDArray[np.uint8]  # B x C x S x S x 3
    states: npt.NDArray[np.float32] = field(default_factory=lambda: np.zeros((1, 0), np.float32))
    wrenches: npt.NDArray[np.float32] = field(default_factory=lambda: np.zeros((1, 0, 6), np.float32))


def chunk_arrays(
    config: ChunkModelConfig, inputs: PolicyInput, resize: Callable[[Any], npt.NDArray[np.uint8]]
) -> ChunkArrays:
    """A `PolicyInput` as `config`'s net's input arrays (a batch of one, each image through `resize`), checked
    against what the net reads.

    Raises:
        TrainerError: a camera, the pose, the opening or the wrench it reads is missing, or of another shape.
    """
    missing = [c for c in config.cameras if c not in inputs.images]
    if missing:
        raise TrainerError(
            f"this policy reads cameras {', '.join(config.cameras)}; the input lacks {', '.join(missing)} "
            f"(it has: {', '.join(inputs.images) or 'none'})"
        )
    images = np.stack([resize(inputs.images[c]) for c in config.cameras])[None]
    out = ChunkArrays(images)
    if config.state_dim:
        opening = config.state_dim > 9
        if opening and inputs.gripper_opening is None:
            raise TrainerError("this policy reads the gripper opening [m] in its state: give gripper_opening")
        state = chunk_state(np.asarray(inputs.pose, dtype=np.float64), [inputs.gripper_opening] if opening else None)
        out = ChunkArrays(images, state)
    if config.wrench_history:
        out = ChunkArrays(images, out.states, wrench_rows(inputs.wrench, config.wrench_history)[None])
    return out


def wrench_rows(wrench: Any, ticks: int) -> npt.NDArray[np.float32]:
    """The latest `ticks` rows of an N x 6 wrench history (oldest first), its first row repeated before it where it
    is shorter, as training fills a demo's first ticks.

    Raises:
        TrainerError: no wrench, or not N x 6.
    """
    if wrench is None:
        raise TrainerError(f"this policy reads the wrist wrench of the last {ticks} ticks: give wrench (N x 6)")
    array = np.asarray(wrench, dtype=np.float32)
    if array.ndim != 2 or array.shape[1] != 6 or not len(array):
        raise TrainerError(f"wrench must be N x 6 (fx fy fz [N], tx ty tz [N m]), oldest first, got {array.shape}")
    array = array[-ticks:]
    return np.concatenate([np.repeat(array[:1], ticks - len(array), axis=0), array]) if len(array) < ticks else array
