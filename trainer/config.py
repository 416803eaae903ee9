"""The trainer room's settings and file names, importable without torch (the CLI derives `train`'s flags from
`TrainConfig`; the lab reads a run's files by these names)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from .errors import TrainerError

# A run directory's files: the best checkpoint by validation loss, the last epoch's (resumable), the loss
# curve, the per-epoch metrics, and the marker a study writes once a run is complete.
BEST, LAST, CURVE, METRICS, COMPLETE = "model.pt", "last.pt", "loss_curve.png", "metrics.csv", "state.json"
CHECKPOINTS = {"best": BEST, "last": LAST}
STAGES = {"resnet18": (2, 2, 2, 2), "resnet34": (3, 4, 6, 3)}  # residual blocks per stage
PRECISIONS = ("fp32", "bf16", "auto")  # auto: bf16 where the device runs it natively, else fp32
TARGET_SCALES = ("axis", "group")
INPUT_NORMS = ("fixed", "image")  # image: each image standardised per channel inside the model
RUNTIMES = ("torch", "onnxruntime")  # where a Policy runs; AUTO picks the fastest installed
AUTO = "auto"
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
        input_norm: "fixed" feeds the trunk the ImageNet-normalised image as it is; "image" first standardises
            each image per colour channel (its own mean and standard deviation over the pixels), inside the
            model, so training, the Policy and every export see the same thing: a global gain or offset per
            channel (exposure, the light's intensity and colour temperature, white balance) then leaves the
            input unchanged.
        down_input: the head also takes which way is down in the camera's frame (3 numbers from the arm's own
            pose, `demotape.robot.down_in_flange`), beside the image's features: the camera's tilt, which the
            image shows only through perspective. Training reads it from the shard's poses, deployment from
            the arm's.
        down_linear: with `down_input`, the down vector also reaches the twist through a linear map of its own
            (3 -> 6), added to the head's output: the form of the scripted teacher's tilt command where the goal
            looks along gravity (the cup's: for small tilts a fixed linear function of it; on a level view such
            as the shelf's the fit explains nothing). Zero in a new TwistNet; training starts it at the
            least-squares fit of the twist on the down vector over the training split (`train`), and the
            image then learns what that fit leaves.
        down_quadratic: with `down_linear`, that map also takes the down vector's six products (3 + 6 -> 6,
            `model.down_terms`), fitted the same way: a level view's tilt correction is a product (the down
            vector's part along the view times its direction across it: on the shelf the linear fit explains
            nothing of wx, wy and this one 24%), and the cup's command bends at larger tilts (61% -> 74%).
        gripper: a 7th output beside the twist, the gripper command's logit (sigmoid: 0 open .. 1 closed). Not a
            setting: `train` gives it to a run whose shard has a `gripper` column (a session with a gripper),
            trained with a binary cross-entropy beside the twist's MSE (docs/trainer.md, "The gripper").
    """

    arch: str = "resnet18"
    image_size: int = 224
    reduce_channels: int = 32
    hidden: int = 256
    base_width: int = 64
    dropout: float = 0.0
    output_stride: int = 32
    input_norm: str = "fixed"
    down_input: bool = False
    down_linear: bool = False
    down_quadratic: bool = False
    gripper: bool = False

    def __post_init__(self) -> None:
        if self.down_linear and not self.down_input:
            raise TrainerError("down_linear is a path for the down input: it needs down_input (--down-input)")
        if self.down_quadratic and not self.down_linear:
            raise TrainerError(
                "down_quadratic adds terms to the down input's linear path: it needs down_linear (--down-linear)"
            )
        if self.arch not in STAGES:
            raise TrainerError(f"ModelConfig.arch must be one of {', '.join(STAGES)}, got {self.arch!r}")
        if self.output_stride not in (16, 32):
            raise TrainerError(f"ModelConfig.output_stride must be 16 or 32, got {self.output_stride}")
        if self.input_norm not in INPUT_NORMS:
            raise TrainerError(
                f"ModelConfig.input_norm must be one of {', '.join(INPUT_NORMS)}, got {self.input_norm!r}"
            )
        if self.image_size < 32 or self.image_size % 32:
            raise TrainerError(f"ModelConfig.image_size must be a multiple of 32 (>= 32), got {self.image_size}")
        for name in ("reduce_channels", "hidden", "base_width"):
            if getattr(self, name) < 1:
                raise TrainerError(f"ModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.dropout < 1:
            raise TrainerError(f"ModelConfig.dropout must be in [0, 1), got {self.dropout}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values; `gripper` only where it is set, so that a checkpoint of a model without the gripper output
        holds the dict it held before there was one (and a demotape from before it reads that checkpoint)."""
        d = asdict(self)
        if not self.gripper:
            del d["gripper"]
        return d


@dataclass(frozen=True)
class TrainConfig:
    """Settings of `demotape train`.

    Attributes:
        shard: the shard directory to train on.
        out_dir: the run directory (metrics.csv, loss_curve.png, model.pt, last.pt).
        epochs: passes over the training split.
        batch_size: images per step (per process under torchrun).
        lr: peak learning rate of AdamW (cosine decay over the epochs).
        weight_decay: AdamW weight decay.
        image_size: model input [px], a multiple of 32.
        arch: "resnet18" or "resnet34".
        pretrained: torchvision ImageNet weights (.pth or .safetensors) for the trunk; None trains from scratch.
        init_from: a demotape checkpoint whose weights the whole model starts from (a warm start: the same
            architecture; the optimizer and learning-rate schedule start fresh), as the learner continues
            its previous checkpoint on a larger shard; None starts from `pretrained` or from scratch.
        device: "auto", "cpu" or "cuda".
        seed: seeds weights, order, augmentation and dropout.
        resume: continue from last.pt after the last completed epoch.
        force: start over in an out_dir that holds a run.
        workers: decoding threads.
        augment: photometric augmentation of training images.
        reduce_channels: channels of the 1x1 reduction.
        hidden: hidden fully connected width.
        base_width: trunk width (64 = real ResNet; smaller for tiny test models).
        max_steps: cap on steps per epoch (quick runs and tests); None runs whole epochs.
        output_stride: the trunk's downsampling, 32 or 16 (see ModelConfig).
        input_norm: "fixed" (the ImageNet normalisation alone) or "image" (each image also standardised per
            colour channel inside the model; see ModelConfig).
        precision: "fp32", "bf16" (autocast: on a CPU with AMX-BF16 or a GPU, 1.5-2x the images/s; the
            weights and the optimizer stay float32; elsewhere torch emulates it, about 10x slower), or "auto"
            (bf16 where the device runs it natively, else fp32; the run records which).
        rotate90: turn each training image by a random multiple of 90 degrees and its twist with it: the
            view after the flange yaws about the optical axis, with the command the teacher would give there
            (exact for a teacher that ignores yaw; see `demotape.dataset.rotate_twist`).
        mirror: flip half the training images across the camera's x axis and mirror their twists: the view
            in the world mirrored across the plane of the camera's x and optical axes, with the command the
            teacher would give there; valid only where the task's goal says its target and goal are symmetric
            so (`goal.mirror`, checked against the target's shape; see `demotape.dataset.mirror_twist`).
        channel_shuffle: show each training image with its colour channels in a random one of their six orders,
            the twist unchanged: the state in a world whose colours are permuted. A demonstration too only where
            the task's scenes draw every colour alike in each channel (cup-varied: any colour of cup, table and
            clutter); on a task whose target is told apart by its colour it teaches the wrong target.
        down_input: the policy also takes which way is down in the camera's frame (`ModelConfig.down_input`).
        down_linear: the down vector also reaches the twist through a linear map of its own
            (`ModelConfig.down_linear`).
        down_quadratic: that map also takes the down vector's six products (`ModelConfig.down_quadratic`).
        target_scale: how targets are normalised: "axis" divides each twist component by its own std over
            the training split; "group" divides the three linear components by one scale (their RMS std) and
            the three angular ones by another, so a component the teacher barely uses (the sim teacher never
            commands yaw: its wz is stick noise, std 0.002 rad/s) is not blown up to unit variance, where the
            loss would spend a sixth of its weight on memorising noise.
        cache_images: decode every image once and keep the decoded, resized pixels in memory for all epochs
            (N x S x S x 3 bytes: 3400 images at 96 px are 94 MB); augmentation still runs per epoch.
        correction_weight: how much more an operator's correction row (origin "correction", from a takeover
            in deployment) counts than a demonstration row: each appears this many times per epoch (IWR's
            intervention re-weighting, by sampling). A whole number >= 1; 1 treats them alike.
        from_recipe: the fields whose values a recipe chose rather than the caller (`train --preset` without
            the flag, `Recipe.train_config` without the field): where the shard's task rules such a setting
            out (rotate90 on a task whose goal fixes the yaw about the optical axis, mirror on one whose goal
            does not say it is mirror-symmetric), the trainer turns it off,
            says why and records it in the checkpoint's `adapted`; a setting asked for explicitly that the task
            rules out is refused.
        policy: the policy family: "regressor" (the paper's TwistNet, one wrist image -> one twist: the default)
            or "chunk" (every camera, the state and the wrench -> the next `chunk` actions; docs/trainer.md, "The
            chunk policy"). The fields below are the chunk policy's; a regressor run refuses them changed.
        chunk: K, the actions the chunk policy gives per tick (this tick's and the next K - 1).
        cameras: the cameras the chunk policy reads: "all" (every camera the shard has, the wrist camera first)
            or their names.
        state_input: the chunk policy reads the flange pose (and the gripper opening where the shard has one).
        wrench_input: it reads the wrist wrench: None where the shard has one, True (refused on a shard without),
            False never.
        wrench_history: H, the ticks of wrench it reads (the latest H rows' samples, oldest first).
        shared_trunk: one image trunk for every camera (True) or one per camera.
    """

    shard: Path
    out_dir: Path
    epochs: int = 20
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    image_size: int = 224
    arch: str = "resnet18"
    pretrained: Path | None = None
    init_from: Path | None = None
    device: str = "auto"
    seed: int = 0
    resume: bool = False
    force: bool = False
    workers: int = 2
    augment: bool = False
    reduce_channels: int = 32
    hidden: int = 256
    base_width: int = 64
    max_steps: int | None = None
    output_stride: int = 32
    input_norm: str = "fixed"
    precision: str = "fp32"
    cache_images: bool = False
    target_scale: str = "axis"
    rotate90: bool = False
    mirror: bool = False
    channel_shuffle: bool = False
    down_input: bool = False
    down_linear: bool = False
    down_quadratic: bool = False
    correction_weight: float = 1.0
    from_recipe: tuple[str, ...] = ()
    policy: str = "regressor"
    chunk: int = 20
    cameras: str | tuple[str, ...] = ALL_CAMERAS
    state_input: bool = True
    wrench_input: bool | None = None
    wrench_history: int = 8
    shared_trunk: bool = True

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise TrainerError(f"TrainConfig.epochs and batch_size must be >= 1, got {self.epochs}, {self.batch_size}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise TrainerError(f"TrainConfig.lr must be > 0, got {self.lr}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise TrainerError(f"TrainConfig.device must be auto, cpu or cuda, got {self.device!r}")
        if self.precision not in PRECISIONS:
            raise TrainerError(f"TrainConfig.precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if self.target_scale not in TARGET_SCALES:
            raise TrainerError(
                f"TrainConfig.target_scale must be one of {', '.join(TARGET_SCALES)}, got {self.target_scale!r}"
            )
        if self.resume and self.force:
            raise TrainerError("TrainConfig: --resume and --force contradict each other")
        if self.init_from is not None and self.pretrained is not None:
            raise TrainerError("TrainConfig: --init-from starts from a whole model; leave --pretrained out")
        if not (self.correction_weight >= 1 and round(self.correction_weight) == self.correction_weight):
            raise TrainerError(
                f"TrainConfig.correction_weight must be a whole number >= 1, got {self.correction_weight}"
            )
        object.__setattr__(self, "from_recipe", tuple(self.from_recipe))
        unknown = sorted(set(self.from_recipe) - {f.name for f in fields(self)})
        if unknown:
            raise TrainerError(f"TrainConfig.from_recipe names no TrainConfig field: {', '.join(unknown)}")
        if not isinstance(self.cameras, str):
            object.__setattr__(self, "cameras", tuple(self.cameras))
        check_chunk_settings(self)
        self.model_config()  # validates arch, image size, widths

    def model_config(self, gripper: bool = False) -> ModelConfig:
        """The architecture this config trains (`gripper`: with the gripper output its shard asks for)."""
        return ModelConfig(
            self.arch,
            self.image_size,
            self.reduce_channels,
            self.hidden,
            self.base_width,
            output_stride=self.output_stride,
            input_norm=self.input_norm,
            down_input=self.down_input,
            down_linear=self.down_linear,
            down_quadratic=self.down_quadratic,
            gripper=gripper,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain values; a regressor run's without the chunk policy's fields."""
        d = asdict(self)
        for key in ("shard", "out_dir", "pretrained", "init_from"):
            d[key] = None if d[key] is None else str(d[key])
        d["from_recipe"] = list(self.from_recipe)
        if self.policy == "regressor":  # a regressor run's record, as it was before the chunk policy
            for key in ("policy", *CHUNK_DEFAULTS):
                del d[key]
        elif not isinstance(self.cameras, str):
            d["cameras"] = list(self.cameras)
        return d


# The chunk policy (docs/trainer.md, "The chunk policy"): the second policy family beside the paper's regressor.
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
