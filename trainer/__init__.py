"""The trainer room: the paper's ResNet twist regressor and the chunk policy, fit on a shard, exported for
deployment."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .chunk_model import ChunkNet
    from .chunk_runner import ChunkRunner
    from .chunking import OpenLoop, TemporalEnsemble, ensemble_weights, temporal_ensemble
    from .config import ChunkModelConfig, ModelConfig, TrainConfig
    from .ensemble import make_ensemble
    from .errors import TrainerError
    from .export import ExportReport, export_onnx, export_torchscript
    from .model import TwistNet
    from .optimize import fuse_batchnorm
    from .policy import ChunkPolicy, MeanTwist, PhysicalTwistNet, Policy
    from .policy_input import PolicyInput, observed_input
    from .recipes import RECIPES, Recipe, recipe
    from .resnet import ResNet, load_torchvision_weights
    from .train import TrainResult, train

__all__ = [
    "ChunkModelConfig",
    "ChunkNet",
    "ChunkPolicy",
    "ChunkRunner",
    "ExportReport",
    "MeanTwist",
    "ModelConfig",
    "OpenLoop",
    "PhysicalTwistNet",
    "Policy",
    "PolicyInput",
    "RECIPES",
    "Recipe",
    "ResNet",
    "TemporalEnsemble",
    "TrainConfig",
    "TrainResult",
    "TrainerError",
    "TwistNet",
    "ensemble_weights",
    "export_onnx",
    "export_torchscript",
    "fuse_batchnorm",
    "load_torchvision_weights",
    "make_ensemble",
    "observed_input",
    "recipe",
    "temporal_ensemble",
    "train",
]

__getattr__, __dir__ = exports(__name__, __file__)
