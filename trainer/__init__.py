"""The trainer room: the paper's ResNet twist regressor, fit on a shard, exported for deployment."""

from __future__ import annotations

from .errors import TrainerError
from .export import ExportReport, export_onnx, export_torchscript
from .model import ModelConfig, TwistNet
from .optimize import fuse_batchnorm
from .policy import PhysicalTwistNet, Policy
from .resnet import ResNet, load_torchvision_weights
from .train import TrainConfig, TrainResult, train

__all__ = [
    "ExportReport",
    "ModelConfig",
    "PhysicalTwistNet",
    "Policy",
    "ResNet",
    "TrainConfig",
    "TrainResult",
    "TrainerError",
    "TwistNet",
    "export_onnx",
    "export_torchscript",
    "fuse_batchnorm",
    "load_torchvision_weights",
    "train",
]
