"""The chunk policy's network: every camera through a ResNet trunk (TwistNet's, without pooling: a 1x1 reduction
keeps where things are in each view), the robot's state and a short wrench history through a small MLP, and a
head giving the next K actions at once (docs/trainer.md, "The chunk policy").

Why a chunk: the paper's regressor maps one wrist image to one twist, so it cannot tell two stages of a task
that look alike, feel a press, or see what the wrist camera hides; the small-data baselines (ACT, Diffusion
Policy) read several cameras and the state and predict a chunk of future actions, which carries a stage through
frames that look alike and smooths the command. This is the CPU-sized form of that: no transformer and no CVAE
(ACT's latent is left out until it measures better here).

One trunk is shared by every camera by default: its features are concatenated in camera order, so the head
knows which camera each came from by position; a learned camera embedding added to them would only be a
constant per camera, which the head's first layer already has as its bias. `shared_trunk=False` gives each
camera its own trunk (twice the trunk's weights for two cameras, the same work per image).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from .config import ChunkModelConfig
from .resnet import ResNet


def _reduction(channels: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(channels, out, 1, bias=False), nn.BatchNorm2d(out), nn.ReLU(inplace=True))


class ChunkNet(nn.Module):
    """(images B x C x 3 x S x S ImageNet-normalised RGB, states B x D_s, wrenches B x H x 6) -> B x K x A: the
    next K normalised twists (then the gripper command's logit where `config.gripper`).

    The states and the wrenches come in physical units (`demotape.dataset.chunk_state`; [N, N m], tool0 frame,
    oldest first) and are normalised inside by the training split's statistics, buffers set once before training
    (`set_input_stats`) and kept in the state dict: training, the Policy and every export normalise alike.
    """

    state_mean: torch.Tensor
    state_std: torch.Tensor
    wrench_mean: torch.Tensor
    wrench_std: torch.Tensor

    def __init__(self, config: ChunkModelConfig) -> None:
        super().__init__()
        self.config = config
        trunks = 1 if config.shared_trunk else len(config.cameras)
        self.trunks = nn.ModuleList(
            ResNet(config.arch, config.base_width, output_stride=config.output_stride) for _ in range(trunks)
        )
        for trunk in self.trunks:
            del trunk.fc, trunk.avgpool  # as TwistNet's
        out_channels = int(self.trunks[0].out_channels)  # type: ignore[arg-type]  # an int attribute of ResNet
        self.reduces = nn.ModuleList(_reduction(out_channels, config.reduce_channels) for _ in range(trunks))
        self.image_features = config.reduce_channels * (config.image_size // config.output_stride) ** 2
        sensed = config.state_dim + 6 * config.wrench_history
        self.sensors = (
            nn.Sequential(
                nn.Linear(sensed, config.state_hidden),
                nn.ReLU(inplace=True),
                nn.Linear(config.state_hidden, config.state_hidden),
                nn.ReLU(inplace=True),
            )
            if sensed
            else None
        )
        width = len(config.cameras) * self.image_features + (config.state_hidden if sensed else 0)
        self.head = nn.Sequential(
            nn.Linear(width, config.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(config.hidden, config.chunk * config.actions),
        )
        self.register_buffer("state_mean", torch.zeros(config.state_dim))
        self.register_buffer("state_std", torch.ones(config.state_dim))
        self.register_buffer("wrench_mean", torch.zeros(6))
        self.register_buffer("wrench_std", torch.ones(6))

    def set_input_stats(
        self,
        state_mean: Sequence[float],
        state_std: Sequence[float],
        wrench_mean: Sequence[float],
        wrench_std: Sequence[float],
    ) -> None:
        """The state's and the wrench's training-split mean and std [their units], which the forward divides by."""
        with torch.no_grad():
            if self.config.state_dim:
                self.state_mean.copy_(torch.as_tensor(state_mean, dtype=torch.float32).reshape(-1))
                self.state_std.copy_(torch.as_tensor(state_std, dtype=torch.float32).reshape(-1))
            if self.config.wrench_history:
                self.wrench_mean.copy_(torch.as_tensor(wrench_mean, dtype=torch.float32).reshape(6))
                self.wrench_std.copy_(torch.as_tensor(wrench_std, dtype=torch.float32).reshape(6))

    def _image_features(self, images: torch.Tensor) -> torch.Tensor:
        """B x C x 3 x S x S -> B x (C x F): each camera's reduced feature map, flattened, in camera order."""
        cameras = len(self.config.cameras)
        if self.config.shared_trunk:  # every camera's image in one batch through the one trunk
            x = self.reduces[0](self.trunks[0].features(images.flatten(0, 1)))  # type: ignore[operator]
            return x.reshape(-1, cameras * self.image_features)
        parts = [
            reduce(trunk.features(images[:, c])).flatten(1)  # type: ignore[operator]
            for c, (trunk, reduce) in enumerate(zip(self.trunks, self.reduces, strict=True))
        ]
        return torch.cat(parts, dim=1)

    def forward(self, images: torch.Tensor, states: torch.Tensor, wrenches: torch.Tensor) -> torch.Tensor:
        parts = [self._image_features(images)]
        if self.sensors is not None:
            dtype, sensed = parts[0].dtype, []
            if self.config.state_dim:
                sensed.append(((states - self.state_mean) / self.state_std).to(dtype))
            if self.config.wrench_history:
                sensed.append(((wrenches - self.wrench_mean) / self.wrench_std).flatten(1).to(dtype))
            parts.append(self.sensors(torch.cat(sensed, dim=1)))
        return self.head(torch.cat(parts, dim=1)).reshape(-1, self.config.chunk, self.config.actions)


class PhysicalChunkNet(nn.Module):
    """ChunkNet with the twist's de-normalisation built in: -> B x K x 6 twists [m/s, rad/s] in the end-effector
    frame (B x K x 7 with the gripper command in [0, 1] last, the sigmoid of its logit)."""

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, net: ChunkNet, mean: Sequence[float], std: Sequence[float]) -> None:
        super().__init__()
        self.net = net
        self.gripper = net.config.gripper
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))

    def forward(self, images: torch.Tensor, states: torch.Tensor, wrenches: torch.Tensor) -> torch.Tensor:
        out = self.net(images, states, wrenches)
        twist = out[..., :6] * self.std + self.mean
        return torch.cat([twist, torch.sigmoid(out[..., 6:])], dim=2) if self.gripper else twist
