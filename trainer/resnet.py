"""ResNet-18/34 in plain torch, with torchvision's parameter names so its ImageNet weights load as they are.

torchvision is not a dependency (its PyPI build pulls a multi-GB CUDA stack here). The module tree mirrors
torchvision.models.resnet: conv1, bn1, relu, maxpool, layer1..layer4 of BasicBlocks (conv1, bn1, conv2,
bn2, downsample.0/.1), avgpool, fc. `base_width` scales every stage's channels (64 is the real ResNet;
smaller widths make tiny test models, which cannot load ImageNet weights).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .config import STAGES


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with a residual connection (torchvision's BasicBlock)."""

    expansion = 1

    def __init__(
        self,
        inplanes: int,
        planes: int,
        stride: int = 1,
        downsample: nn.Module | None = None,
        dilation: tuple[int, int] = (1, 1),
    ) -> None:
        super().__init__()
        d1, d2 = dilation
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride=stride, padding=d1, dilation=d1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, padding=d2, dilation=d2, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet(nn.Module):
    """torchvision's ResNet (BasicBlock variants), classification head included (`fc`).

    `output_stride` 16 replaces layer4's stride by a dilation of 2 (DeepLab's recipe; torchvision's
    `replace_stride_with_dilation` does the same for Bottleneck ResNets): the same parameters, so ImageNet
    weights still load, and twice the feature map's side (7 x 7 -> 14 x 14 at 224 px, 2 x 2 -> 4 x 4 at 64).
    """

    def __init__(
        self, arch: str = "resnet18", base_width: int = 64, num_classes: int = 1000, output_stride: int = 32
    ) -> None:
        super().__init__()
        if arch not in STAGES:
            raise ValueError(f"unknown arch {arch!r}; choose from {', '.join(STAGES)}")
        if output_stride not in (16, 32):
            raise ValueError(f"output_stride must be 16 or 32, got {output_stride}")
        self.output_stride = output_stride
        self.arch, self.base_width = arch, base_width
        self.inplanes = base_width
        self.conv1 = nn.Conv2d(3, base_width, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(base_width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        blocks = STAGES[arch]
        self.layer1 = self._stage(base_width, blocks[0], 1)
        self.layer2 = self._stage(base_width * 2, blocks[1], 2)
        self.layer3 = self._stage(base_width * 4, blocks[2], 2)
        self.layer4 = self._stage(base_width * 8, blocks[3], 2, dilate=output_stride == 16)
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(base_width * 8, num_classes)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    @property
    def out_channels(self) -> int:
        """Channels of the last stage's feature map."""
        return self.base_width * 8

    def _stage(self, planes: int, blocks: int, stride: int, dilate: bool = False) -> nn.Sequential:
        # A dilated stage: the first convolution (where the stride was) keeps dilation 1, the rest use 2.
        first, rest = ((1, 2), (2, 2)) if dilate else ((1, 1), (1, 1))
        stride = 1 if dilate else stride
        downsample = None
        if stride != 1 or self.inplanes != planes:
            downsample = nn.Sequential(
                nn.Conv2d(self.inplanes, planes, 1, stride=stride, bias=False), nn.BatchNorm2d(planes)
            )
        layers = [BasicBlock(self.inplanes, planes, stride, downsample, first)]
        self.inplanes = planes
        layers += [BasicBlock(planes, planes, dilation=rest) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The last stage's feature map (before global pooling): B x out_channels x H/s x W/s, s = output_stride."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        return self.layer4(self.layer3(self.layer2(self.layer1(x))))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(torch.flatten(self.avgpool(self.features(x)), 1))


def load_torchvision_weights(model: ResNet, state: dict[str, Any]) -> list[str]:
    """Copies a torchvision ResNet state dict into `model`'s trunk (fc is skipped); returns the keys loaded.

    Raises:
        ValueError: a trunk parameter is missing or has another shape (another architecture).
    """
    own = {k: v for k, v in model.state_dict().items() if not k.startswith("fc.")}
    missing = sorted(set(own) - set(state))
    if missing:
        raise ValueError(f"{len(missing)} trunk parameters missing (e.g. {missing[0]}): not a {model.arch} state dict")
    bad = [k for k in own if tuple(state[k].shape) != tuple(own[k].shape)]
    if bad:
        raise ValueError(
            f"{len(bad)} parameters have other shapes (e.g. {bad[0]}: {tuple(state[bad[0]].shape)} vs "
            f"{tuple(own[bad[0]].shape)}): not a {model.arch} at width {model.base_width}"
        )
    model.load_state_dict({k: state[k] for k in own}, strict=False)
    return sorted(own)
