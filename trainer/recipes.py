"""Training recipes: named sets of `TrainConfig` settings, measured on this project's studies.

A recipe is the training half of a study preset (`demotape.lab.PRESETS` adds how the demos are recorded and
sliced); `demotape train --preset NAME` starts from one, and any flag given explicitly wins.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from .config import TrainConfig
from .errors import TrainerError


@dataclass(frozen=True)
class Recipe:
    """The `TrainConfig` settings of a recipe (each field is the TrainConfig field of the same name).

    Attributes:
        image_size: policy input [px].
        epochs: training epochs.
        batch_size: training batch size.
        lr: peak learning rate.
        base_width: the ResNet-18 trunk's width (64 is the paper's; the fast recipe's 32: docs/results).
        output_stride: the trunk's downsampling (16: layer4 dilated, twice the feature map's side).
        precision: "fp32", "bf16" (autocast) or "auto" (bf16 where the hardware runs it, else fp32).
        target_scale: "axis" or "group" target normalisation.
        rotate90: the quarter-turn augmentation (turned off on a task whose goal fixes the yaw).
        mirror: the mirror augmentation (turned off on a task whose goal does not say it is mirror-symmetric).
        augment: the photometric augmentation (brightness, contrast, saturation, pixel noise).
        channel_shuffle: the colour channels of each image in a random order (for tasks whose scenes draw every
            colour alike).
        input_norm: "fixed" or "image" (each image standardised per channel inside the model).
        down_input: the policy also takes which way is down in the camera's frame (the arm's tilt).
        down_linear: with down_input, the down vector also reaches the twist through a linear map of its own.
        down_quadratic: with down_linear, that map also takes the down vector's six products.
        policy: the policy family, "regressor" (the paper's) or "chunk" (docs/trainer.md, "The chunk policy").
    """

    image_size: int
    epochs: int
    batch_size: int = 32
    lr: float = 1e-3
    base_width: int = 64
    output_stride: int = 32
    precision: str = "fp32"
    target_scale: str = "axis"
    rotate90: bool = False
    mirror: bool = False
    augment: bool = False
    channel_shuffle: bool = False
    input_norm: str = "fixed"
    down_input: bool = False
    down_linear: bool = False
    down_quadratic: bool = False
    policy: str = "regressor"

    def to_dict(self) -> dict[str, Any]:
        """Plain values; a regressor recipe's without `policy`, as recipes were before the chunk policy (so what a
        study and a run record of one is unchanged)."""
        d = asdict(self)
        if self.policy == "regressor":
            del d["policy"]
        return d

    def settings(self) -> dict[str, Any]:
        """The TrainConfig fields this recipe sets, images cached (every epoch after the first skips the decode)."""
        return {**self.to_dict(), "cache_images": True}

    def train_config(self, shard: Path, out_dir: Path, **changes: Any) -> TrainConfig:
        """The TrainConfig of this recipe; `changes` are TrainConfig fields to set besides (seed, resume, or
        another epochs or image size). The recipe's settings not in `changes` are marked `from_recipe`, so the
        trainer may adapt them to the shard's task (a caller that asked for them itself passes `from_recipe`)."""
        settings = self.settings()
        chosen = tuple(k for k in settings if k not in changes)
        return TrainConfig(shard, out_dir, **{**settings, "from_recipe": chosen, **changes})


RECIPE_FIELDS = tuple(f.name for f in fields(Recipe))

RECIPES = {
    # About 13 minutes per training seed on a 2-core CPU (docs/results/results.md: what each setting did,
    # measured). 96 px through a half-width ResNet-18 with layer4 dilated keeps a 6 x 6 feature map; the
    # quarter-turn augmentation is what took cup-16 from 12/18 to 18/18.
    "fast": Recipe(
        image_size=96,
        epochs=20,
        base_width=32,
        output_stride=16,
        precision="auto",  # bf16 with AMX (what the committed studies trained in), fp32 elsewhere
        target_scale="group",
        rotate90=True,
        # Where the task's goal is mirror-symmetric (goal.mirror): the yaw tasks' counterpart of the quarter
        # turn, which they cannot use (docs/results/tasks: the mug without it).
        mirror=True,
    ),
    # The chunk policy at the fast recipe's size: every camera, the state and the wrench, the next 20 actions
    # (docs/trainer.md, "The chunk policy"); no quarter turns or mirror, which only the wrist view follows.
    "chunk": Recipe(
        image_size=96,
        epochs=20,
        base_width=32,
        output_stride=16,
        precision="auto",
        target_scale="group",
        policy="chunk",
    ),
    # As the paper: 224 px, the full ResNet-18 (7 x 7 cells), 30 epochs; meant for a GPU.
    "paper": Recipe(image_size=224, epochs=30),
}


def recipe(name: str) -> Recipe:
    """The recipe `name`.

    Raises:
        TrainerError: an unknown name (the message lists the known ones).
    """
    try:
        return RECIPES[name]
    except KeyError:
        raise TrainerError(f"unknown recipe {name!r}; choose from {', '.join(RECIPES)}") from None
