"""A run against its shard's task: the checkpoint carries the task; the quarter-turn augmentation, wrong where the
goal fixes the yaw about the optical axis, is turned off (and said) when a recipe chose it and refused when asked;
the mirror runs only where the goal says it is mirror-symmetric (a recipe's is off elsewhere, an asked one refused)."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import pytest

from demotape.cli import build_parser, main
from demotape.cli.trainer import train_settings
from demotape.dataset import Shard
from demotape.robot import load_task
from demotape.trainer import RECIPES, Policy, TrainConfig, TrainerError, train
from demotape.trainer.adapt import adapt_to_task
from tests._tasks import yaw_task

TINY = dict(epochs=1, batch_size=16, image_size=64, base_width=8, hidden=32, reduce_channels=8, max_steps=2)


def test_a_checkpoint_carries_its_shards_task(toy_shard: Path, tmp_path: Path) -> None:
    train(TrainConfig(toy_shard, tmp_path / "run", **TINY), say=lambda line: None)  # type: ignore[arg-type]
    meta = Policy.load(tmp_path / "run" / "model.pt").meta
    assert meta["task"] == Shard(toy_shard).task_entry and meta["task"]["name"] == "cup"
    assert set(meta["task"]) == {"name", "digest", "source", "spec"}
    assert meta["adapted"] == {}


def test_the_fast_recipe_on_a_yaw_task_trains_without_quarter_turns_and_says_why(
    yaw_shard: Path, tmp_path: Path
) -> None:
    config = RECIPES["fast"].train_config(yaw_shard, tmp_path / "run", precision="fp32", **TINY)
    assert config.rotate90 and "rotate90" in config.from_recipe and "epochs" not in config.from_recipe
    said: list[str] = []
    train(config, say=said.append)
    why = "task mugtest's goal fixes the yaw about the optical axis (goal.yaw_axis); a quarter turn would teach the "
    assert [line for line in said if "rotate90" in line] == [
        f"rotate90 off (the recipe's quarter-turn augmentation): {why}wrong yaw"
    ]
    for name in ("model.pt", "last.pt"):
        meta = Policy.load(tmp_path / "run" / name).meta
        assert meta["adapted"] == {"rotate90": f"off: {why}wrong yaw"}
        assert meta["train"]["rotate90"] is False  # what the run did
        assert meta["task"]["name"] == "mugtest" and meta["task"]["spec"]["goal"]["yaw_axis"] == [1.0, 0.0, 0.0]


def test_rotate90_asked_for_on_a_yaw_task_is_refused(yaw_shard: Path, tmp_path: Path) -> None:
    with pytest.raises(TrainerError, match="rotate90 was asked for, but task mugtest's goal fixes the yaw"):
        train(TrainConfig(yaw_shard, tmp_path / "run", rotate90=True, **TINY), say=lambda line: None)  # type: ignore[arg-type]
    assert not (tmp_path / "run").exists()
    # A recipe's rotate90 that the caller names again is the caller's.
    asked = RECIPES["fast"].train_config(yaw_shard, tmp_path / "run", rotate90=True, **TINY)
    with pytest.raises(TrainerError, match="rotate90 was asked for"):
        train(asked, say=lambda line: None)


def test_the_cli_adapts_a_presets_rotate90_and_refuses_the_flag(
    yaw_shard: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def settings(*flags: str) -> dict[str, object]:
        return train_settings(build_parser().parse_args(["train", "SHARD", "--out", "RUN", *flags]))

    assert "rotate90" in settings("--preset", "fast")["from_recipe"]  # type: ignore[operator]
    explicit = settings("--preset", "fast", "--rotate90", "--epochs", "3")
    assert explicit["rotate90"] is True and not {"rotate90", "epochs"} & set(explicit["from_recipe"])  # type: ignore[arg-type]
    assert "from_recipe" not in settings("--rotate90")
    code = main(["train", str(yaw_shard), "--out", str(tmp_path / "run"), "--preset", "fast", "--rotate90"])
    assert code == 2 and "rotate90 was asked for" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_task_where_yaw_does_not_matter_keeps_the_recipes_quarter_turns(toy_shard: Path, tmp_path: Path) -> None:
    config = RECIPES["fast"].train_config(toy_shard, tmp_path / "run")
    said: list[str] = []
    cup = replace(config, mirror=False)  # the recipe's mirror is for mirror-symmetric goals only
    assert adapt_to_task(config, Shard(toy_shard).task(), said.append) == (cup, {}) and said == []
    fixed, adapted = adapt_to_task(config, yaw_task(), said.append)
    assert not fixed.rotate90 and set(adapted) == {"rotate90"} and len(said) == 1
    off = RECIPES["fast"].train_config(toy_shard, tmp_path / "run", rotate90=False, mirror=False)
    assert adapt_to_task(off, yaw_task(), said.append) == (off, {})  # nothing to adapt when it is off


def test_from_recipe_names_only_train_config_fields(toy_shard: Path, tmp_path: Path) -> None:
    with pytest.raises(TrainerError, match="from_recipe names no TrainConfig field: fps"):
        TrainConfig(toy_shard, tmp_path, from_recipe=("fps",))


def test_a_recipes_mirror_runs_only_where_the_goal_is_mirror_symmetric(toy_shard: Path, tmp_path: Path) -> None:
    config = RECIPES["fast"].train_config(toy_shard, tmp_path / "run")
    assert config.mirror and "mirror" in config.from_recipe
    said: list[str] = []
    mirrored, adapted = adapt_to_task(config, yaw_task(mirror=True), said.append)
    assert mirrored.mirror and not mirrored.rotate90 and set(adapted) == {"rotate90"}  # the mug's recipe
    plain, adapted = adapt_to_task(config, yaw_task(), said.append)
    assert not plain.mirror and not plain.rotate90 and set(adapted) == {"rotate90"}
    cup, adapted = adapt_to_task(config, Shard(toy_shard).task(), said.append)
    assert not cup.mirror and cup.rotate90 and adapted == {}  # the cup trains as it always did
    assert len(said) == 2  # the two rotate90 lines; a recipe's mirror needs no word where it does not apply


def test_mirror_asked_for_on_a_task_without_goal_mirror_is_refused(
    toy_shard: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(TrainerError, match="mirror was asked for, but task cup's goal does not say"):
        train(TrainConfig(toy_shard, tmp_path / "run", mirror=True, **TINY), say=lambda line: None)  # type: ignore[arg-type]
    assert not (tmp_path / "run").exists()
    code = main(["train", str(toy_shard), "--out", str(tmp_path / "run"), "--mirror"])
    assert code == 2 and "train this shard without --mirror" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("name", "tool"), [("push", "pusher"), ("press", "probe"), ("pick-place", "gripper")])
def test_a_task_with_a_tool_trains_without_quarter_turns(name: str, tool: str, tmp_path: Path) -> None:
    task = load_task(name)
    assert not task.goal.yaw_matters  # the goal alone would keep them: the tool in the image does not
    said: list[str] = []
    fixed, adapted = adapt_to_task(RECIPES["fast"].train_config(tmp_path, tmp_path / "run"), task, said.append)
    why = f"task {name} has a tool ({tool}) fixed in the wrist image; a quarter turn would show it where it never is"
    assert not fixed.rotate90 and adapted["rotate90"].startswith(f"off: {why}")
    assert said == [f"rotate90 off (the recipe's quarter-turn augmentation): {adapted['rotate90'][5:]}"]
    with pytest.raises(TrainerError, match=re.escape(f"rotate90 was asked for, but {why}")):
        adapt_to_task(TrainConfig(tmp_path, tmp_path / "run", rotate90=True), task, said.append)
