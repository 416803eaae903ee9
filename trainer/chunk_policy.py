"""The chunk policy at deployment: `policy.act(PolicyInput)` -> the next K actions, as every policy answers it
(the regressor's `act` gives a chunk of one), in ONNX Runtime where it is installed, else in torch."""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from demotape.dataset import IMAGENET_MEAN, IMAGENET_STD, chunk_state, normalize_batch

from .chunk_config import ChunkModelConfig
from .chunk_model import ChunkNet, PhysicalChunkNet
from .config import AUTO
from .errors import TrainerError
from .policy import Policy, PolicyInput, best_runtime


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
class _Arrays:
    images: npt.NDArray[np.uint8]  # B x C x S x S x 3
    states: npt.NDArray[np.float32] = field(default_factory=lambda: np.zeros((1, 0), np.float32))
    wrenches: npt.NDArray[np.float32] = field(default_factory=lambda: np.zeros((1, 0, 6), np.float32))


class ChunkPolicy(Policy):
    """A trained chunk policy (`TrainConfig.policy = "chunk"`): `policy.act(PolicyInput)` -> K x 6 float64, the
    next K twists [m/s, rad/s] in the end-effector frame from this tick on (K x 7 with `has_gripper`: the gripper
    command in [0, 1] last). Load with `Policy.load`; `cameras`, `needs_state`, `wrench_history` say what its
    `PolicyInput` must hold. It reads several inputs, so `policy(image)` and `batch(images)` refuse; `act` is
    the one call every policy answers."""

    def __init__(
        self,
        model: PhysicalChunkNet,
        config: ChunkModelConfig,
        meta: dict[str, Any],
        device: torch.device,
        runtime: str = AUTO,
    ) -> None:
        self.config = config
        super().__init__(model, config.image_size, meta, device, runtime)  # type: ignore[arg-type]

    @property
    def chunk(self) -> int:
        """K, the actions `act` gives per tick."""
        return self.config.chunk

    @property
    def cameras(self) -> tuple[str, ...]:
        """The cameras it reads, by name, every one needed in `PolicyInput.images`."""
        return self.config.cameras

    @property
    def needs_state(self) -> bool:
        """Whether it reads the flange pose (and the gripper opening, where it was trained with one)."""
        return self.config.state_dim > 0

    @property
    def wrench_history(self) -> int:
        """H, the ticks of wrench it reads (0: none)."""
        return self.config.wrench_history

    @property
    def output_name(self) -> str:
        """Its ONNX graph's output: `action`, B x K x 6 (B x K x 7 with the gripper command)."""
        return "action"

    def _onnx_session(self) -> Any:
        try:
            import onnxruntime
        except ImportError:
            raise TrainerError("runtime onnxruntime needs the onnxruntime package") from None
        names = feed_names(self.config, "rgb_")
        graph = onnx_bytes(
            NamedFeeds(self._fused, self.config, uint8=True), self.config, example_feeds(self.config, 1, True), names
        )
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        options.inter_op_num_threads = 1  # one graph, run op by op: a second pool would only contend
        return onnxruntime.InferenceSession(graph, options, providers=["CPUExecutionProvider"])

    def arrays(self, inputs: PolicyInput) -> _Arrays:
        """A `PolicyInput` as the net's input arrays (a batch of one), checked against what the policy reads.

        Raises:
            TrainerError: a camera, the pose, the opening or the wrench it reads is missing, or of another shape.
        """
        missing = [c for c in self.cameras if c not in inputs.images]
        if missing:
            raise TrainerError(
                f"this policy reads cameras {', '.join(self.cameras)}; the input lacks {', '.join(missing)} "
                f"(it has: {', '.join(inputs.images) or 'none'})"
            )
        images = np.stack([self._resized([inputs.images[c]])[0] for c in self.cameras])[None]
        out = _Arrays(images)
        if self.needs_state:
            opening = self.config.state_dim > 9
            if opening and inputs.gripper_opening is None:
                raise TrainerError("this policy reads the gripper opening [m] in its state: give gripper_opening")
            state = chunk_state(
                np.asarray(inputs.pose, dtype=np.float64), [inputs.gripper_opening] if opening else None
            )
            out = _Arrays(images, state)
        if self.wrench_history:
            out = _Arrays(images, out.states, _history(inputs.wrench, self.wrench_history)[None])
        return out

    def act(self, inputs: PolicyInput) -> npt.NDArray[np.float64]:
        """The next K actions from this tick's inputs: K x 6 twists [m/s, rad/s], end-effector frame (K x 7 with the
        gripper command in [0, 1] last).

        Raises:
            TrainerError: the input lacks what the policy reads (`arrays`).
        """
        a = self.arrays(inputs)
        feeds = [a.images[:, c] for c in range(len(self.cameras))]
        feeds += [a.states] * self.needs_state + [a.wrenches] * bool(self.wrench_history)
        if self._session is not None:
            names = feed_names(self.config, "rgb_")
            return np.asarray(self._session.run(["action"], dict(zip(names, feeds, strict=True)))[0][0], np.float64)
        images = normalize_batch(torch.from_numpy(a.images).permute(0, 1, 4, 2, 3).to(self.device))
        with torch.inference_mode():
            out = self._fused(
                images, torch.from_numpy(a.states).to(self.device), torch.from_numpy(a.wrenches).to(self.device)
            )
        return out[0].cpu().numpy().astype(np.float64)

    def batch(self, images: Any, downs: Any = None) -> npt.NDArray[np.float64]:
        """Refused: a chunk policy reads a `PolicyInput` per tick (`act`)."""
        raise TrainerError("a chunk policy reads every camera, the state and the wrench: call policy.act(PolicyInput)")

    def __call__(self, image: Any, down: Any = None) -> npt.NDArray[np.float64]:
        """Refused: a chunk policy reads a `PolicyInput` per tick (`act`)."""
        raise TrainerError("a chunk policy reads every camera, the state and the wrench: call policy.act(PolicyInput)")

    @classmethod
    def from_checkpoint(cls, path: str | Path, data: Mapping[str, Any], device: str, runtime: str) -> ChunkPolicy:
        """A chunk run's checkpoint dict (`Policy.load` reads the file and hands it over).

        Raises:
            TrainerError: weights that do not fit the recorded architecture, or twist statistics that are not 6
                numbers each.
        """
        try:
            model = dict(data["model"])
            config = ChunkModelConfig(**{**model, "cameras": tuple(model["cameras"])})
            net = ChunkNet(config)
            net.load_state_dict(data["state_dict"])
        except (KeyError, TypeError, RuntimeError) as err:
            detail = " ".join(str(err).split())[:200]
            raise TrainerError(f"{path}: weights do not match the recorded chunk architecture: {detail}") from None
        stats = [data.get(key) for key in ("twist_mean", "twist_std")]
        if not all(isinstance(v, list) and len(v) == 6 for v in stats):
            raise TrainerError(f"{path}: twist_mean and twist_std must hold 6 numbers each: not a usable checkpoint")
        physical = PhysicalChunkNet(net, *stats).to(device)  # type: ignore[arg-type]
        meta = {k: v for k, v in data.items() if k != "state_dict"}
        if runtime == AUTO:
            runtime = best_runtime() if torch.device(device).type == "cpu" else "torch"
        return cls(physical, config, meta, torch.device(device), runtime)


def _history(wrench: Any, ticks: int) -> npt.NDArray[np.float32]:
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
