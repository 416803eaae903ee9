"""`experiment` at tiny size: every stage, the results files, and a rerun that skips what is done."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demotape.player import ExperimentConfig, PlayerError, experiment
from demotape.recorder.info import inspect_mcap

POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "side", "offset": [-0.06, 0.05, 0.04]}]'


def test_experiment_runs_every_stage_and_resumes(tmp_path: Path) -> None:
    poses = tmp_path / "poses.json"
    poses.write_text(POSES)
    config = ExperimentConfig(
        tmp_path / "study", minutes=(0.3, 0.6), poses=poses, trials=1, timeout_s=1.0, overrides={"epochs": 1}
    )
    said: list[str] = []
    rows = experiment(config, say=said.append)
    assert [r["name"] for r in rows] == ["cup-0.3", "cup-0.6"]
    assert rows[0]["images"] <= rows[1]["images"] and all(r["trials"] == 2 for r in rows)
    study = tmp_path / "study"
    for name in ("results.md", "results.json", "success_vs_minutes.png"):
        assert (study / name).exists(), name
    table = (study / "results.md").read_text()
    assert "| cup-0.6 | 0.6 |" in table and "paper images" in table
    assert json.loads((study / "results.json").read_text())["rows"] == json.loads(json.dumps(rows))
    (study / "deploy" / "cup-0.6" / "report.json").unlink()  # as if killed during the last deployment
    again: list[str] = []
    rows2 = experiment(config, say=again.append)
    recording = next(study.glob("recordings/*.mcap")).name
    assert again[:6] == [
        f"1/5 recording: done ({recording})",
        "2/5 slicing: done",
        "3/5 training cup-0.3: done",
        "4/5 deploying cup-0.3: done",
        "3/5 training cup-0.6: done",
        "4/5 deploying cup-0.6: 1 trials per pose",
    ]
    assert [r["images"] for r in rows2] == [r["images"] for r in rows]
    # The fast preset records DART demos and deploys each run's final epoch.
    teacher = json.loads(inspect_mcap(next(study.glob("recordings/*.mcap")))["metadata"]["demotape.session"]["teacher"])
    assert teacher["perturb"] == 0.3
    report = json.loads((study / "deploy" / "cup-0.3" / "report.json").read_text())
    assert report["config"]["policy"] == str(study / "runs" / "cup-0.3" / "last.pt")


def test_a_preset_checkpoint_must_be_last_or_best(tmp_path: Path) -> None:
    with pytest.raises(PlayerError, match="'last' or 'best'"):
        ExperimentConfig(tmp_path, overrides={"checkpoint": "final"}).settings()
