"""The study header names the augmentations as the trainer ran them on the study's task, and the levers a study
changed from its preset (`--set`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.lab import LabError
from demotape.lab._study_report import _as_trained, _changed, _spatial_augmentations
from demotape.lab.config import ExperimentConfig
from demotape.lab.presets import parse_overrides
from demotape.trainer import RECIPES

OFF = ", no quarter-turn augmentation (the recipe's, off: the task rules it out)"


@pytest.mark.parametrize(
    ("task", "recipe", "said"),
    [
        ("cup", "fast", ", quarter-turn augmentation"),
        ("shelf", "fast", ", quarter-turn augmentation, mirror augmentation (the task's goal is mirror-symmetric)"),
        ("mug", "fast", OFF + ", mirror augmentation (the task's goal is mirror-symmetric)"),
        ("cup", "paper", ""),
    ],
)
def test_the_header_says_what_trained(task: str, recipe: str, said: str, tmp_path: Path) -> None:
    assert _spatial_augmentations(ExperimentConfig(tmp_path, task=task, preset=recipe)) == said


@pytest.mark.parametrize(
    ("task", "ran", "asked"),
    [
        ("cup", {"rotate90": True, "mirror": False}, {"mirror": True}),  # the cup's goal is not mirror-symmetric
        ("shelf", {"rotate90": True, "mirror": True}, {}),
        ("mug", {"rotate90": False, "mirror": True}, {"rotate90": True}),  # the mug's handle fixes the yaw
        ("push", {"rotate90": False, "mirror": False}, {"rotate90": True, "mirror": True}),  # a pusher in view
    ],
)
def test_results_settings_say_what_trained_and_asked_what_the_preset_asked(
    task: str, ran: dict[str, bool], asked: dict[str, bool], tmp_path: Path
) -> None:
    trained, differs = _as_trained(ExperimentConfig(tmp_path, task=task))
    assert {f: getattr(trained, f) for f in ran} == ran and differs == asked
    assert RECIPES["fast"].rotate90 and RECIPES["fast"].mirror  # what the preset asks for every task


def test_a_lever_set_on_the_command_line_reaches_the_recipe_and_the_header(tmp_path: Path) -> None:
    changes = parse_overrides("augment=true, epochs=30,perturb=0.2")
    assert changes == {"augment": True, "epochs": 30, "perturb": 0.2}
    config = ExperimentConfig(tmp_path, overrides=changes)
    s = config.settings()
    assert s.recipe.augment and s.recipe.epochs == 30 and s.perturb == 0.2
    assert s.train_config(tmp_path, tmp_path).augment
    assert _spatial_augmentations(config) == ", quarter-turn augmentation, photometric augmentation"
    assert _changed(config) == " Changed from the fast preset: augment=true, epochs=30, perturb=0.2."
    assert _changed(ExperimentConfig(tmp_path)) == ""


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("augment", "FIELD=VALUE"),
        ("augmnt=true", "unknown preset field 'augmnt'"),
        ("augment=yes", "augment is a switch: true or false"),
        ("epochs=many", r"epochs takes a number \(int\)"),
    ],
)
def test_a_bad_lever_is_one_line(text: str, said: str) -> None:
    with pytest.raises(LabError, match=said):
        parse_overrides(text)


def test_an_unknown_override_is_refused_before_anything_runs(tmp_path: Path) -> None:
    with pytest.raises(LabError, match="unknown preset field"):
        ExperimentConfig(tmp_path, overrides={"augmnt": True})
    with pytest.raises(LabError, match="precision must be one of"):
        ExperimentConfig(tmp_path, overrides={"precision": "fp33"})
