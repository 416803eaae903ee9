"""A task's `[recipe]`: study preset fields the task is taught with, applied under `--set`, left out of the task's
digest, and checked field by field (one line each, nothing written) wherever a command takes `--task`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demotape.cli import main
from demotape.lab._study_report import _changed
from demotape.lab.config import ExperimentConfig
from demotape.lab.presets import task_preset, task_recipe
from demotape.robot import TaskError, load_task
from demotape.robot.task.load import task_from_dict

GREEN_BOX = Path(__file__).parents[1] / "data" / "tasks" / "green_box.toml"


def _spec(tmp_path: Path, recipe: str, name: str = "box.toml") -> Path:
    path = tmp_path / name
    path.write_text(GREEN_BOX.read_text() + "\n[recipe]\n" + recipe + "\n")
    return path


def test_the_recipe_changes_the_preset_and_not_the_task(tmp_path: Path) -> None:
    path = _spec(tmp_path, 'input_norm = "image"\nepochs = 12\nperturb = 0.2')
    task = load_task(path)
    assert task.recipe == {"input_norm": "image", "epochs": 12, "perturb": 0.2}
    # The same task: sessions recorded before the recipe was measured stay this task's.
    assert task.digest() == load_task(GREEN_BOX).digest()
    assert task_from_dict(task.to_dict()).recipe == task.recipe  # it travels with the spec (sessions, shards)
    s = task_preset("fast", task)
    assert (s.recipe.input_norm, s.recipe.epochs, s.perturb) == ("image", 12, 0.2)
    assert s.recipe.image_size == 96  # the rest is the preset's
    assert task_preset("fast", GREEN_BOX.as_posix()).recipe.input_norm == "fixed"


def test_a_study_trains_with_it_and_set_wins(tmp_path: Path) -> None:
    path = _spec(tmp_path, 'input_norm = "image"\nepochs = 12')
    config = ExperimentConfig(tmp_path, task=str(path), overrides={"epochs": 3})
    s = config.settings()
    assert (s.recipe.input_norm, s.recipe.epochs) == ("image", 3)
    trained = s.train_config(tmp_path, tmp_path, seed=0)
    assert trained.input_norm == "image" and "input_norm" in trained.from_recipe
    assert _changed(config) == (
        " The task's recipe ([recipe] in its spec) changes the fast preset: input_norm=image, epochs=12."
        " Changed from the fast preset and the task: epochs=3."
    )
    assert _changed(ExperimentConfig(tmp_path, task="cup")) == ""


def test_an_edited_spec_is_read_again(tmp_path: Path) -> None:
    path = _spec(tmp_path, "epochs = 12")
    assert task_recipe(str(path)) == {"epochs": 12}
    path.write_text(GREEN_BOX.read_text() + "\n[recipe]\nepochs = 13\n")
    import os

    os.utime(path, ns=(1, 10**18))  # a new mtime however fast the rewrite came
    assert task_recipe(str(path)) == {"epochs": 13}


def test_the_built_in_tasks_recipes_are_good() -> None:
    for name in ("cup", "cup-varied", "mug", "shelf"):
        task_recipe(name)
    assert task_recipe("cup") == {}  # the cup trains with the fast preset as the committed study did


BAD = [
    ("epocs = 12", "unknown key recipe.epocs; valid keys: augment, base_width, batch_size, channel_shuffle, check"),
    ('epochs = "12"', "recipe.epochs = '12': must be a whole number"),
    ("epochs = 12.5", "recipe.epochs = 12.5: must be a whole number"),
    ("augment = 1", "recipe.augment = 1: must be true or false"),
    ("input_norm = 1", "recipe.input_norm = 1: must be a string"),
    ('input_norm = "imag"', "recipe.input_norm = 'imag': "),
    ("epochs = 0", "recipe.epochs = 0: "),
    ("lr = -0.1", "recipe.lr = -0.1: "),
    ('checkpoint = "first"', "recipe.checkpoint = 'first': Preset.checkpoint must be 'last' or 'best'"),
    ("epochs = [12]", "recipe.epochs = [12]: must be one value (true/false, a number or a string)"),
    ("down_linear = true", "recipe.down_linear = True: down_linear is a path for the down input: it needs down_input"),
    ("down_quadratic = true\ndown_input = true", "recipe.down_quadratic = True: down_quadratic adds terms to the down"),
]


def test_a_value_that_needs_another_key_is_good_beside_it(tmp_path: Path) -> None:
    path = _spec(tmp_path, "down_linear = true\ndown_input = true")
    assert task_recipe(load_task(path)) == {"down_linear": True, "down_input": True}
    path = _spec(tmp_path, "down_quadratic = true\ndown_linear = true\ndown_input = true")
    assert task_recipe(load_task(path)) == {"down_quadratic": True, "down_linear": True, "down_input": True}


@pytest.mark.parametrize(("line", "said"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_recipe_value_is_one_line(line: str, said: str, tmp_path: Path) -> None:
    path = _spec(tmp_path, line)
    with pytest.raises(TaskError) as err:
        task_recipe(load_task(path)) if "[" not in line else load_task(path)
    (only,) = err.value.lines
    assert only.startswith(f"{path}: ") and said in only, only


def test_every_bad_key_is_its_own_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _spec(tmp_path, 'epocs = 12\ninput_norm = "imag"\naugment = true')
    assert main(["tasks", "check", str(path)]) == 1
    _, err = capsys.readouterr()
    lines = err.splitlines()
    assert len(lines) == 2 and "recipe.epocs" in lines[0] and "recipe.input_norm" in lines[1]


@pytest.mark.parametrize(
    "command",
    [["record", "--minutes", "0.1"], ["teleop"], ["deploy", "--force-task", "no-such-run/model.pt"], ["experiment"]],
    ids=lambda c: c[0],
)
def test_a_bad_recipe_is_refused_before_anything_is_written(
    command: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _spec(tmp_path, "epochs = 0")
    out = tmp_path / "out"
    assert main([*command, "--out", str(out), "--task", str(path)]) == 2
    _, err = capsys.readouterr()
    (line,) = [x for x in err.splitlines() if x]
    assert line.startswith(f"demotape {command[0]}: error: {path}: recipe.epochs = 0: ")
    assert not out.exists()


def test_the_commands_checked_are_read_off_the_parser() -> None:
    from demotape.cli import _takes_task_spec, build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    checked = {name for name in sub.choices if _takes_task_spec(parser, name)}
    # `dataset export --task TEXT` is LeRobot's task string, not a spec; `tasks show` loads its own argument
    assert checked == {"record", "teleop", "deploy", "experiment", "quickstart"}


def test_results_json_says_the_tasks_recipe(tmp_path: Path) -> None:
    from demotape.lab._study_report import write_results

    path = _spec(tmp_path, 'input_norm = "image"')
    config = ExperimentConfig(tmp_path / "study", task=str(path), minutes=(4.0,), holdout_minutes=())
    config.out_dir.mkdir()
    write_results(config, [], {})
    results = json.loads((tmp_path / "study" / "results.json").read_text())
    assert results["task_recipe"] == {"input_norm": "image"}
    assert results["settings"]["input_norm"] == "image"
