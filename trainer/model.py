"""The paper's twist regressor: a ResNet trunk without its pooling and classifier, then a 1x1 channel
reduction, flatten, new fully connected layers and 6 outputs, the end-effector twist (vx, vy, vz, wx, wy, wz);
on a task with a gripper a 7th, the gripper command's logit (`ModelConfig.gripper`).

Defaults and why (docs/trainer.md): 32 reduction channels keep the flattened feature small (32 x 7 x 7 =
1568 at 224 px) while keeping the spatial layout that says where the cup is, which global pooling would
throw away; one hidden layer of 256 units is enough for a 6-D output and trains fast from a small shard.
"""

from __future__ import annotations

import torch
from torch import nn

from .config import ModelConfig
from .resnet import ResNet

GRIPPER_OUTPUTS = 7  # the twist's 6, then the gripper command's logit


class TwistNet(nn.Module):
    """Image (B x 3 x S x S, ImageNet-normalised RGB) -> normalised twist (B x 6; with `config.gripper` B x 7, the
    gripper command's logit last: its output layer is 7 wide, the rest as without it); with `config.down_input`,
    also which way is down in the camera's frame (B x 3), joined to the image's features before the head (and,
    with `config.down_linear`, mapped linearly onto the twist beside it, by itself or with its products,
    `down_terms`)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.trunk = ResNet(config.arch, config.base_width, output_stride=config.output_stride)
        del self.trunk.fc, self.trunk.avgpool  # removed, as in the paper
        cells = (config.image_size // config.output_stride) ** 2
        self.reduce = nn.Sequential(
            nn.Conv2d(self.trunk.out_channels, config.reduce_channels, 1, bias=False),
            nn.BatchNorm2d(config.reduce_channels),
            nn.ReLU(inplace=True),
        )
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(config.reduce_channels * cells + (3 if config.down_input else 0), config.hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(config.dropout),
            nn.Linear(config.hidden, GRIPPER_OUTPUTS if config.gripper else 6),
        )
        if config.down_linear:
            # Zero here, so the net is the one without it; `train` starts it at the least-squares fit of the
            # twist on the down vector (the teacher's tilt command is about linear in it).
            self.down_twist = nn.Linear(9 if config.down_quadratic else 3, 6)
            nn.init.zeros_(self.down_twist.weight)
            nn.init.zeros_(self.down_twist.bias)

    def forward(self, x: torch.Tensor, down: torch.Tensor | None = None) -> torch.Tensor:
        if self.config.input_norm == "image":
            x = standardize(x)
        features = self.reduce(self.trunk.features(x))
        if not self.config.down_input:
            return self.head(features)
        if down is None:
            raise ValueError("this TwistNet takes which way is down in the camera's frame too (down_input)")
        down = down.to(features.dtype)
        out = self.head[1:](torch.cat([self.head[0](features), down], dim=1))
        if not self.config.down_linear:
            return out
        tilt = self.down_twist(self.down_path_inputs(down))  # onto the twist alone, never the gripper's logit
        # The config, not the output's shape, says which: a traced export keeps no Python test on a tensor.
        return torch.cat([out[:, :6] + tilt, out[:, 6:]], dim=1) if self.config.gripper else out + tilt

    def down_path_inputs(self, down: torch.Tensor) -> torch.Tensor:
        """What the down path (`down_twist`) maps onto the twist: the down vectors, with `down_quadratic` their
        `down_terms`; `train` fits the path's start on the same."""
        return down_terms(down) if self.config.down_quadratic else down


def down_terms(down: torch.Tensor) -> torch.Tensor:
    """B x 3 down vectors -> B x 9: the vector and its six products (x², y², z², xy, xz, yz), the inputs of the
    down path with `ModelConfig.down_quadratic`. A level goal's tilt correction is such a product (the part of
    down along the view times its direction across it), and for the cup's tilts of up to 30 degrees the
    teacher's command bends away from linear."""
    x, y, z = down.unbind(dim=1)
    return torch.stack([x, y, z, x * x, y * y, z * z, x * y, x * z, y * z], dim=1)


INPUT_EPS = 0.01  # added to an image's std (ImageNet-normalised units: the cup scene's 0.35-0.5, at 40% light 0.1-0.2)


def standardize(x: torch.Tensor) -> torch.Tensor:
    """Each image of B x C x H x W standardised per channel: its own mean 0 and (about) standard deviation 1,
    `INPUT_EPS` keeping a near-uniform image from amplifying its noise."""
    mean = x.mean(dim=(2, 3), keepdim=True)
    std = x.std(dim=(2, 3), keepdim=True)
    return (x - mean) / (std + INPUT_EPS)
