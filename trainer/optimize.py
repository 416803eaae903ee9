"""Inference-time rewrites: fold each BatchNorm into the convolution before it (exact in eval mode)."""

from __future__ import annotations

import copy
from typing import Any

import torch
from torch import nn


def _fold(conv: Any, bn: Any) -> nn.Conv2d:
    """A convolution computing bn(conv(x)) with BN's running statistics."""
    fused: Any = nn.Conv2d(
        conv.in_channels,
        conv.out_channels,
        conv.kernel_size,
        conv.stride,
        conv.padding,
        conv.dilation,
        conv.groups,
        bias=True,
    ).to(conv.weight.device)
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    with torch.no_grad():
        fused.weight.copy_(conv.weight * scale.view(-1, 1, 1, 1))
        bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    return fused


def fuse_batchnorm(model: nn.Module) -> nn.Module:
    """An eval-mode copy of `model` with every (Conv2d, BatchNorm2d) pair folded into one Conv2d.

    Pairs are found by name in the ResNet layout (conv1/bn1, conv2/bn2, downsample.0/.1) and in
    nn.Sequential runs (the TwistNet reduction); the BatchNorm becomes an identity.
    """
    model = copy.deepcopy(model).eval()
    for module in list(model.modules()):
        children = dict(module.named_children())
        for conv_name, bn_name in (("conv1", "bn1"), ("conv2", "bn2")):
            conv, bn = children.get(conv_name), children.get(bn_name)
            if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                setattr(module, conv_name, _fold(conv, bn))
                setattr(module, bn_name, nn.Identity())
        if isinstance(module, nn.Sequential):
            items = list(module)
            for i in range(len(items) - 1):
                if isinstance(items[i], nn.Conv2d) and isinstance(items[i + 1], nn.BatchNorm2d):
                    module[i] = _fold(items[i], items[i + 1])
                    module[i + 1] = nn.Identity()
    return model
