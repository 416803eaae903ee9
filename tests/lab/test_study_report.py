"""A study's results files hold the paths it was given and wrote relative to the study directory, so they read
the same wherever the study is moved or copied (and older, absolute ones still join to it)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from demotape.lab._study_report import in_study, write_results
from demotape.lab.config import ExperimentConfig
from demotape.robot.task import builtin_text

CELL = {"trials": 2, "successes": 1, "success_rate": 0.5, "mean_time_to_goal_s": 3.0}
OVER = {"successes": 1, "trials": 2, "success_rate_mean": 0.5, "success_rate_min": 0.5, "success_rate_max": 0.5}


def _write(out: Path, task: str, condition: str) -> tuple[dict[str, Any], str]:
    out.mkdir(parents=True)
    config = ExperimentConfig(out, task=task, minutes=(4.0,), conditions=(condition,))
    seed = {"seed": 0, "policy": str(out / "runs" / "cup-4" / "seed-0" / "last.pt"), "default": CELL}
    rows = [{"name": "cup-4", "minutes": 4.0, "images": 600, "recorded_s": 240.0, "seeds": [seed], "default": OVER}]
    dagger = [
        {
            "shard": "cup-4",
            "minutes": 4.0,
            "seed": 0,
            "round": 1,
            "collect": {"takeovers": 3},
            "human_minutes": 4.5,
            "correction_s": 30.0,
            "images": 700,
            "policy": str(out / "dagger" / "cup-4" / "seed-0" / "round-1" / "run" / "last.pt"),
            "default": CELL,
        }
    ]
    sets = [{"name": "lab", "ref": condition, "conditions": [{"name": "dim", "description": "the lights dimmed"}]}]
    write_results(config, rows, {"record": 1.0}, dagger, [], sets, 10.0)
    assert rows[0]["seeds"][0]["policy"] == seed["policy"]  # the caller's rows are left as they were
    return json.loads((out / "results.json").read_text()), (out / "results.md").read_text()


@pytest.mark.parametrize("relative", [False, True], ids=["absolute-dir", "dir-relative-to-cwd"])
def test_results_hold_paths_relative_to_the_study(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, relative: bool
) -> None:
    monkeypatch.chdir(tmp_path)
    base = Path("studies") if relative else tmp_path / "studies"
    base.mkdir()
    (base / "shelf-j.toml").write_text(builtin_text("shelf").replace('name = "shelf"', 'name = "shelf-j"', 1))
    out = base / "shelf-run"
    results, md = _write(out, str(base / "shelf-j.toml"), str(base / "lab.toml"))
    assert results["task"] == "../shelf-j.toml" and results["condition_sets"][0]["ref"] == "../lab.toml"
    assert results["rows"][0]["seeds"][0]["policy"] == "runs/cup-4/seed-0/last.pt"
    assert results["dagger"][0]["policy"] == "dagger/cup-4/seed-0/round-1/run/last.pt"
    assert "task ../shelf-j.toml)" in md and "each condition of `../lab.toml`" in md
    assert str(tmp_path) not in json.dumps(results) + md and "studies/" not in json.dumps(results) + md
    for path in (results["task"], results["rows"][0]["seeds"][0]["policy"]):
        assert (out / path).resolve().is_relative_to(tmp_path / "studies")


def test_built_in_names_stay_names_and_old_absolute_paths_still_join(tmp_path: Path) -> None:
    results, md = _write(tmp_path / "study", "cup", "default")
    assert results["task"] == "cup" and results["condition_sets"][0]["ref"] == "default"
    assert md.startswith("# demotape experiment (fast preset, task cup)")
    old = "/work/studies/shelf-D/runs/shelf-16/seed-0/last.pt"  # as results files held before
    assert (
        tmp_path / "study" / old == Path(old)
        and in_study(old, Path("/work/studies/shelf-D")) == "runs/shelf-16/seed-0/last.pt"
    )
