"""The paper's twist regressor: a ResNet trunk without its pooling and classifier, then a 1x1 channel
reduction, flatten, new fully connected layers and 6 outputs, the end-effector twist (vx, vy, vz, wx, wy, wz).

Defaults and why (docs/trainer.md): 32 reduction channels keep the flattened feature small (32 x 7 x 7 =
1568 at 224 px) while keeping the spatial layout that says where the cup is, which global pooling would
throw away; one hidden layer of 256 units is enough for a 6-D output and trains fast from a small shard.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn

from .errors import TrainerError
from .resnet import STAGES, ResNet


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of a TwistNet.

    Attributes:
        arch: trunk, "resnet18" or "resnet34".
        image_size: square input size [px]; a multiple of 32.
        reduce_channels: output channels of the new 1x1 convolution.
        hidden: width of the new hidden fully connected layer.
        base_width: trunk width (64 is the real ResNet; smaller for tiny test models).
        dropout: dropout before the output layer.
        output_stride: the trunk's downsampling, 32 (the ResNet) or 16 (layer4 dilated instead of strided):
            the feature map the head flattens is image_size / output_stride cells on a side. The point of
            dropping global pooling is to keep where the cup is; at 64 px and stride 32 only 2 x 2 cells
            are left of it, at stride 16 4 x 4.
    """

    arch: str = "resnet18"
    image_size: int = 224
    reduce_channels: int = 32
    hidden: int = 256
    base_width: int = 64
    dropout: float = 0.0
    output_stride: int = 32

    def __post_init__(self) -> None:
        if self.arch not in STAGES:
            raise TrainerError(f"ModelConfig.arch must be one of {', '.join(STAGES)}, got {self.arch!r}")
        if self.output_stride not in (16, 32):
            raise TrainerError(f"ModelConfig.output_stride must be 16 or 32, got {self.output_stride}")
        if self.image_size < 32 or self.image_size % 32:
            raise TrainerError(f"ModelConfig.image_size must be a multiple of 32 (>= 32), got {self.image_size}")
        for name in ("reduce_channels", "hidden", "base_width"):
            if getattr(self, name) < 1:
                raise TrainerError(f"ModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.dropout < 1:
            raise TrainerError(f"ModelConfig.dropout must be in [0, 1), got {self.dropout}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values."""
        return asdict(self)


class TwistNet(nn.Module):
    """Image (B x 3 x S x S, ImageNet-normalised RGB) -> normalised twist (B x 6)."""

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
            nn.Linear(config.reduce_channels * cells, config.hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(config.dropout),
            nn.Linear(config.hidden, 6),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.reduce(self.trunk.features(x)))
