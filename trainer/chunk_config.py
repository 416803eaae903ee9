"""The chunk policy's architecture and the `TrainConfig` settings that only it takes (importable without torch).

The chunk policy (docs/trainer.md, "The chunk policy") is the second policy family beside the paper's regressor:
every camera of the shard, the robot's state and a short wrench history in, the next K actions out.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from .errors import TrainerError

POLICIES = ("regressor", "chunk")  # the paper's TwistNet (the default), and the chunk policy
ALL_CAMERAS = "all"
# TrainConfig fields the chunk policy alone reads, at their defaults; a regressor run refuses them changed, and
# its checkpoint leaves them out (as it was before the chunk policy).
CHUNK_DEFAULTS: dict[str, Any] = {
    "chunk": 20,
    "cameras": ALL_CAMERAS,
    "state_input": True,
    "wrench_input": None,
    "wrench_history": 8,
    "shared_trunk": True,
}
# The regressor's settings that turn or pick the wrist view alone, which a chunk's other cameras, state and
# future actions would not follow.
WRIST_ONLY = ("rotate90", "mirror", "channel_shuffle", "down_input", "down_linear", "down_quadratic")


@dataclass(frozen=True)
class ChunkModelConfig:
    """Architecture of a ChunkNet.

    Attributes:
        cameras: the cameras it reads, by name, in its input order (the wrist camera is "wrist").
        chunk: K, the actions it gives per tick: this tick's and the next K - 1 ticks'.
        state_dim: the state vector's length (`demotape.dataset.chunk_state`: 9, 10 with the gripper opening;
            0 without the state input).
        wrench_history: H, the ticks of wrench it reads (0: none).
        gripper: each action ends with the gripper command's logit (a shard with a gripper).
        shared_trunk: one image trunk for every camera (its features concatenated in camera order, so the head
            knows each camera by position) or one trunk per camera.
        arch: the trunk, "resnet18" or "resnet34".
        image_size: square input size [px] of every camera, a multiple of 32.
        base_width: trunk width (64 the real ResNet).
        output_stride: the trunk's downsampling, 16 or 32 (as `ModelConfig`).
        reduce_channels: channels of each camera's 1x1 reduction.
        hidden: width of the head's hidden layer.
        state_hidden: width of the state and wrench MLP's output.
    """

    cameras: tuple[str, ...]
    chunk: int = 20
    state_dim: int = 9
    wrench_history: int = 8
    gripper: bool = False
    shared_trunk: bool = True
    arch: str = "resnet18"
    image_size: int = 96
    base_width: int = 32
    output_stride: int = 16
    reduce_channels: int = 32
    hidden: int = 256
    state_hidden: int = 64

    def __post_init__(self) -> None:
        from .config import STAGES

        object.__setattr__(self, "cameras", tuple(self.cameras))
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise TrainerError(f"ChunkModelConfig.cameras must name one or more cameras once each, got {self.cameras}")
        if self.arch not in STAGES:
            raise TrainerError(f"ChunkModelConfig.arch must be one of {', '.join(STAGES)}, got {self.arch!r}")
        if self.output_stride not in (16, 32):
            raise TrainerError(f"ChunkModelConfig.output_stride must be 16 or 32, got {self.output_stride}")
        if self.image_size < 32 or self.image_size % 32:
            raise TrainerError(f"ChunkModelConfig.image_size must be a multiple of 32 (>= 32), got {self.image_size}")
        for name in ("chunk", "base_width", "reduce_channels", "hidden", "state_hidden"):
            if getattr(self, name) < 1:
                raise TrainerError(f"ChunkModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("state_dim", "wrench_history"):
            if getattr(self, name) < 0:
                raise TrainerError(f"ChunkModelConfig.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def actions(self) -> int:
        """Each action's components: the twist's 6, 7 with the gripper command."""
        return 7 if self.gripper else 6

    def to_dict(self) -> dict[str, Any]:
        """Plain values (cameras as a list), as a checkpoint keeps them."""
        return {**asdict(self), "cameras": list(self.cameras)}


def check_chunk_settings(config: Any) -> None:
    """Refuses a `TrainConfig`'s chunk settings that cannot be, naming the field: a chunk setting changed on a
    regressor run, a value out of range, or a wrist-only view asked for with the chunk policy (one a recipe
    chose, `from_recipe`, is turned off by the trainer instead)."""
    if config.policy not in POLICIES:
        raise TrainerError(f"TrainConfig.policy must be one of {', '.join(POLICIES)}, got {config.policy!r}")
    if config.policy == "regressor":
        changed = [k for k, v in CHUNK_DEFAULTS.items() if getattr(config, k) != v]
        if changed:
            raise TrainerError(
                f"TrainConfig.{changed[0]} is a setting of the chunk policy: it needs policy='chunk' (--policy chunk)"
            )
        return
    if config.chunk < 1:
        raise TrainerError(f"TrainConfig.chunk must be >= 1 (actions per tick), got {config.chunk}")
    if config.wrench_history < 1:
        raise TrainerError(
            f"TrainConfig.wrench_history must be >= 1 tick, got {config.wrench_history} (wrench_input=False: none)"
        )
    cameras = config.cameras
    if cameras != ALL_CAMERAS and (
        isinstance(cameras, str) or not cameras or len(set(cameras)) != len(cameras) or not all(cameras)
    ):
        raise TrainerError(f"TrainConfig.cameras must be 'all' or camera names, each once, got {cameras!r}")
    asked = [k for k in WRIST_ONLY if getattr(config, k) and k not in config.from_recipe]
    if asked:
        raise TrainerError(
            f"TrainConfig.{asked[0]} turns or reads the wrist view alone, which a chunk's other cameras, state and "
            "future actions would not follow: not with policy='chunk'"
        )
    if config.correction_weight != 1:
        raise TrainerError("TrainConfig.correction_weight: the chunk policy does not re-weight corrections yet (1)")
