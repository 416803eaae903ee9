"""`experiment --baseline DIR --rule FILE` at tiny size: the rule stored before the first stage and refused once
changed, the comparison with the baseline in results.md and results.json, and `compare` applying the stored
rule; bad rule files refused in one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from demotape.lab import ExperimentConfig, LabError, experiment
from demotape.lab.rule import load_rule

POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "side", "offset": [-0.06, 0.05, 0.04]}]'
TINY = {"epochs": 1, "base_width": 8, "image_size": 64}
RULE = 'adopt_if = "no worse"\nminutes = 0.3\nposes = "default"\n'


def _config(tmp_path: Path, name: str, overrides: dict[str, Any] | None = None, **kwargs: Any) -> ExperimentConfig:
    poses = tmp_path / "poses.json"
    poses.write_text(POSES)
    base: dict[str, Any] = dict(minutes=(0.3,), holdout_poses=None, poses=poses, trials=1, timeout_s=1.0)
    return ExperimentConfig(tmp_path / name, overrides={**TINY, **(overrides or {})}, **{**base, **kwargs})


def test_a_lever_study_stores_its_rule_first_and_reports_the_comparison(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from demotape.cli import main

    experiment(_config(tmp_path, "base"), say=lambda line: None)
    rule = tmp_path / "rule.toml"
    rule.write_text(RULE)
    lever = _config(tmp_path, "lever", baseline=tmp_path / "base", rule=rule)
    said: list[str] = []
    experiment(lever, say=said.append)
    stored = json.loads((tmp_path / "lever" / "rule.json").read_text())
    stages = json.loads((tmp_path / "lever" / "stages.json").read_text())
    assert stored["text"] == RULE and stored["adopt_if"] == "no worse" and stored["stored_at"]
    assert (tmp_path / "lever" / "rule.json").stat().st_mtime_ns <= (
        tmp_path / "lever" / "stages.json"
    ).stat().st_mtime_ns
    assert "record" in stages
    results = json.loads((tmp_path / "lever" / "results.json").read_text())
    assert results["rule"] == stored and results["baseline"]["study"] == "../base"
    comparison = results["baseline"]["comparison"]
    # The same recipe, seed and trials: every trial the same outcome, a pair for each.
    pairs = comparison["overall"]["pairs"]
    assert comparison["paired"] and pairs["only_a"] == pairs["only_b"] == 0
    assert pairs["both"] + pairs["neither"] == 2 and comparison["overall"]["verdict"] == "no difference shown"
    assert results["baseline"]["decision"]["adopt"] is True  # no worse: adopted
    md = (tmp_path / "lever" / "results.md").read_text()
    assert "## The decision rule" in md and "adopt if A is not better (0.3 min, default poses, 95% interval)" in md
    assert "## Against the baseline `../base`" in md and "**Decision: adopt**" in md
    assert "`demotape compare ../base .` in the study's directory" in md and "from 2 start poses x 1 trials" in md

    # `compare` applies the rule the lever study stored.
    assert main(["compare", str(tmp_path / "base"), str(tmp_path / "lever")]) == 0
    out = capsys.readouterr().out
    assert "rule: adopt if A is not better" in out and out.rstrip().endswith("adopt B")

    # A rule changed after the study began is refused, before anything runs again.
    rule.write_text(RULE.replace("no worse", "better"))
    with pytest.raises(LabError, match=r"started under another rule .* start a new study"):
        experiment(lever, say=lambda line: None)
    assert json.loads((tmp_path / "lever" / "rule.json").read_text()) == stored


def test_a_rule_given_to_a_study_that_began_without_one_is_refused(tmp_path: Path) -> None:
    study = _config(tmp_path, "plain")
    study.out_dir.mkdir()
    (study.out_dir / "stages.json").write_text('{"record": 1.0}')
    (tmp_path / "rule.toml").write_text(RULE)
    with pytest.raises(LabError, match="began without a rule; a rule must come before the study's first stage"):
        experiment(_config(tmp_path, "plain", rule=tmp_path / "rule.toml"), say=lambda line: None)
    assert not (study.out_dir / "rule.json").exists()


def test_a_baseline_that_is_no_study_is_refused_before_anything_runs(tmp_path: Path) -> None:
    with pytest.raises(LabError, match="neither a deploy run"):
        experiment(_config(tmp_path, "lever", baseline=tmp_path), say=lambda line: None)
    assert not (tmp_path / "lever" / "stages.json").exists()
    with pytest.raises(LabError, match="is the study itself"):
        _config(tmp_path, "lever", baseline=tmp_path / "lever")


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ('adopt_if = "maybe"', "adopt_if must be one of 'better', 'no worse'"),
        ('adopt_if = "better"\nminute = 16', "unknown key 'minute'"),
        ("minutes = 16", "adopt_if is missing"),
        ('adopt_if = "better"\nminutes = 16\nshard = "cup-16"', "shard or minutes, not both"),
        ("adopt_if = better", "rule .*rule.toml"),
    ],
)
def test_a_bad_rule_is_one_line(text: str, said: str, tmp_path: Path) -> None:
    (tmp_path / "rule.toml").write_text(text)
    with pytest.raises(LabError, match=said) as err:
        load_rule(tmp_path / "rule.toml")
    assert "\n" not in str(err.value)


def test_a_chunk_study_trains_chunk_policies_and_deploys_them_as_its_preset_says(tmp_path: Path) -> None:
    """`experiment --preset chunk --set chunk_execution=open-loop,open_loop_steps=5` at tiny size: the runs are
    chunk policies, their trials run open-loop 5 steps, and results.json says so."""
    from demotape.lab.presets import parse_overrides

    changes = parse_overrides("chunk_execution=open-loop,open_loop_steps=5")
    experiment(_config(tmp_path, "chunk", changes, preset="chunk"), say=lambda line: None)
    results = json.loads((tmp_path / "chunk" / "results.json").read_text())
    assert results["settings"]["policy"] == "chunk" and results["settings"]["chunk_execution"] == "open-loop"
    report = json.loads((tmp_path / "chunk" / "deploy" / "cup-0.3" / "seed-0" / "poses" / "report.json").read_text())
    assert report["config"]["chunk_execution"] == "open-loop" and report["config"]["open_loop_steps"] == 5
    assert "ensemble_m" not in report["config"] or report["config"]["ensemble_m"] is None


def test_a_chunk_setting_without_the_chunk_preset_or_with_an_ensemble_is_refused(tmp_path: Path) -> None:
    with pytest.raises(LabError, match="chunk_execution is a chunk policy's setting: use --preset chunk"):
        ExperimentConfig(tmp_path, overrides={"chunk_execution": "open-loop"})
    with pytest.raises(LabError, match="an ensemble of chunk policies is not supported"):
        ExperimentConfig(tmp_path, preset="chunk", overrides={"members": 2})
    with pytest.raises(LabError, match="must be 'ensemble' or 'open-loop'"):
        ExperimentConfig(tmp_path, preset="chunk", overrides={"chunk_execution": "sometimes"})
