"""The study header names the spatial augmentations as the trainer ran them on the study's task."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.lab._study_report import _spatial_augmentations
from demotape.lab.config import ExperimentConfig
from demotape.trainer import RECIPES

OFF = ", no quarter-turn augmentation (the recipe's, off: the task's goal fixes the yaw)"


@pytest.mark.parametrize(
    ("task", "recipe", "said"),
    [
        ("cup", "fast", ", quarter-turn augmentation"),
        ("shelf", "fast", ", quarter-turn augmentation"),
        ("mug", "fast", OFF + ", mirror augmentation (the task's goal is mirror-symmetric)"),
        ("cup", "paper", ""),
    ],
)
def test_the_header_says_what_trained(task: str, recipe: str, said: str, tmp_path: Path) -> None:
    assert _spatial_augmentations(ExperimentConfig(tmp_path, task=task), RECIPES[recipe]) == said
