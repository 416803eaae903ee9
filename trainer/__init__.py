"""The trainer room: the paper's ResNet twist regressor, fit on a shard, exported for deployment."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .config import ModelConfig, TrainConfig
    from .ensemble import make_ensemble
    from .errors import TrainerError
    from .export import ExportReport, export_onnx, export_torchscript
    from .model import TwistNet
    from .optimize import fuse_batchnorm
    from .policy import MeanTwist, PhysicalTwistNet, Policy
    from .recipes import RECIPES, Recipe, recipe
    from .resnet import ResNet, load_torchvision_weights
    from .train import TrainResult, train

__all__ = [
    "ExportReport",
    "MeanTwist",
    "ModelConfig",
    "PhysicalTwistNet",
    "Policy",
    "RECIPES",
    "Recipe",
    "ResNet",
    "TrainConfig",
    "TrainResult",
    "TrainerError",
    "TwistNet",
    "export_onnx",
    "export_torchscript",
    "fuse_batchnorm",
    "load_torchvision_weights",
    "make_ensemble",
    "recipe",
    "train",
]

__getattr__, __dir__ = exports(__name__, __file__)
