"""`experiment` at tiny size: every stage, the results files, seeds, a rerun that skips what is done, and the
same study from the same seed."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from demotape.lab import ExperimentConfig, LabError, experiment
from demotape.recorder.info import inspect_mcap

POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "side", "offset": [-0.06, 0.05, 0.04]}]'
TINY = {"epochs": 1, "base_width": 8}


def _config(tmp_path: Path, name: str, **kwargs: Any) -> ExperimentConfig:
    poses = tmp_path / "poses.json"
    poses.write_text(POSES)
    base: dict[str, Any] = dict(minutes=(0.3, 0.6), poses=poses, trials=1, timeout_s=1.0, overrides=TINY)
    base.update(kwargs)
    return ExperimentConfig(tmp_path / name, **base)


def _outcomes(rows: list[dict[str, Any]]) -> list[Any]:
    """Everything a study measured, without the paths and timings that differ between two directories."""
    out = []
    for r in rows:
        for run in r["seeds"]:
            for key in ("default", "holdout"):
                if key in run:
                    out.append((r["name"], r["images"], run["seed"], key, run[key]["successes"]))
    return out


def test_experiment_runs_every_stage_with_seeds_and_resumes(tmp_path: Path) -> None:
    config = _config(tmp_path, "study", seeds=2, holdout_minutes=(0.6,))
    said: list[str] = []
    rows = experiment(config, say=said.append)
    assert [r["name"] for r in rows] == ["cup-0.3", "cup-0.6"]
    assert rows[0]["images"] <= rows[1]["images"]
    assert [run["seed"] for run in rows[0]["seeds"]] == [0, 1]
    assert rows[0]["default"]["trials"] == 4 and "holdout" not in rows[0]  # 2 poses x 1 trial x 2 seeds
    assert rows[1]["holdout"]["trials"] == 18  # the 9 held-out poses x 1 trial x 2 seeds
    study = tmp_path / "study"
    for name in ("results.md", "results.json", "success_vs_minutes.png", "stages.json"):
        assert (study / name).exists(), name
    table = (study / "results.md").read_text()
    assert "| cup-0.6 | 0.6 |" in table and "paper images" in table and "held-out poses" in table
    assert "## Where the time went" in table and "| train | 4 |" in table and "| deploy | 6 |" in table
    assert "| seed-0 | |" in table and "| seed-1 | |" in table  # each seed's own wall time
    results = json.loads((study / "results.json").read_text())
    in_study = [
        {**r, "seeds": [{**s, "policy": f"runs/{r['name']}/seed-{s['seed']}/last.pt"} for s in r["seeds"]]}
        for r in rows
    ]
    assert results["rows"] == json.loads(json.dumps(in_study)) and results["seeds"] == [0, 1]  # paths in the study
    assert all(Path(s["policy"]).is_relative_to(study) for r in rows for s in r["seeds"])  # as returned: usable here
    stages = json.loads((study / "stages.json").read_text())
    assert {"record", "slice", "train/cup-0.3/seed-1", "deploy/cup-0.6/seed-0/holdout"} <= set(stages)
    assert results["stage_seconds"] == stages
    assert results["wall_clock_s"] > 0 and "min a training seed (a resumed study's earlier runs" in table
    (study / "deploy" / "cup-0.6" / "seed-1" / "poses" / "report.json").unlink()  # killed in the last deploy
    again: list[str] = []
    rows2 = experiment(config, say=again.append)
    recording = next(study.glob("recordings/*.mcap")).name
    assert again[:4] == [
        f"1/5 recording: done ({recording})",
        "2/5 slicing: done",
        "3/5 training cup-0.3 seed 0: done",
        "4/5 deploying cup-0.3 seed 0, poses poses: done",
    ]
    assert "4/5 deploying cup-0.6 seed 1, poses poses: 1 trials per pose" in again
    assert _outcomes(rows2) == _outcomes(rows)
    assert json.loads((study / "stages.json").read_text())["record"] == stages["record"]  # kept, not re-timed
    # The fast preset records DART demos and deploys each run's final epoch.
    teacher = json.loads(inspect_mcap(next(study.glob("recordings/*.mcap")))["metadata"]["demotape.session"]["teacher"])
    assert teacher["perturb"] == 0.3
    report = json.loads((study / "deploy" / "cup-0.3" / "seed-0" / "poses" / "report.json").read_text())
    assert report["config"]["policy"] == str(study / "runs" / "cup-0.3" / "seed-0" / "last.pt")
    # A rerun under another rule refuses to mix its trials with the finished ones, before writing anything.
    before = (study / "results.json").read_text()
    with pytest.raises(LabError, match=r"seed-0/poses/report.json was deployed with stall_s 5.0 \(asked None\)"):
        experiment(replace(config, stall_s=None), say=lambda line: None)
    with pytest.raises(LabError, match=r"trials 1 \(asked 2\)"):
        experiment(replace(config, trials=2), say=lambda line: None)
    assert (study / "results.json").read_text() == before


def test_the_same_seed_gives_the_same_study_trial_for_trial(tmp_path: Path) -> None:
    """Two studies from scratch with one seed: the same split, the same training, the same trials."""
    a = experiment(_config(tmp_path, "a", minutes=(1.0,), holdout_poses=None), say=lambda line: None)
    b = experiment(_config(tmp_path, "b", minutes=(1.0,), holdout_poses=None), say=lambda line: None)
    manifests = [json.loads((tmp_path / s / "shards" / "cup-1" / "manifest.json").read_text()) for s in "ab"]
    splits = [[d for _, d in m["split"]["val_demos"]] for m in manifests]
    assert splits[0] and splits[0] == splits[1]  # the sessions' ids differ; the split does not
    assert manifests[0]["sources"][0]["session_id"] != manifests[1]["sources"][0]["session_id"]
    trials = []
    for study in "ab":
        report = json.loads((tmp_path / study / "deploy" / "cup-1" / "seed-0" / "poses" / "report.json").read_text())
        trials.append([(t["pose"], t["steps"], t["final_offset_m"], t["final_tilt_deg"]) for t in report["trials"]])
    assert trials[0] == trials[1]
    metrics = [(tmp_path / s / "runs" / "cup-1" / "seed-0" / "metrics.csv").read_text().splitlines() for s in "ab"]
    assert [line.split(",")[1] for line in metrics[0]] == [line.split(",")[1] for line in metrics[1]]  # train loss
    assert _outcomes(a) == _outcomes(b)


def test_preset_and_seed_errors_name_the_field(tmp_path: Path) -> None:
    with pytest.raises(LabError, match="'last' or 'best'"):
        ExperimentConfig(tmp_path, overrides={"checkpoint": "final"}).settings()
    with pytest.raises(LabError, match="seeds must be >= 1"):
        ExperimentConfig(tmp_path, seeds=0)


def test_dagger_rounds_aggregate_corrections_and_report_human_minutes(tmp_path: Path) -> None:
    config = _config(
        tmp_path,
        "dagger",
        minutes=(0.3,),
        timeout_s=3.0,
        holdout_poses=None,
        dagger=1,
        dagger_trials=2,
        correction_weight=2,
    )
    said: list[str] = []
    rows = experiment(config, say=said.append)
    study = tmp_path / "dagger"
    results = json.loads((study / "results.json").read_text())
    (d,) = results["dagger"]
    assert (d["shard"], d["seed"], d["round"]) == ("cup-0.3", 0, 1)
    assert d["collect"]["trials"] == 2 and d["default"]["trials"] == 2
    assert d["human_minutes"] == pytest.approx(0.3 + d["correction_s"] / 60)
    if d["collect"]["takeovers"]:
        shard = json.loads(
            (study / "dagger" / "cup-0.3" / "seed-0" / "round-1" / "cup-0.3-dagger1" / "manifest.json").read_text()
        )
        assert shard["frames"] == rows[0]["images"] + shard["corrections"]["frames"] and d["correction_s"] > 0
        assert shard["extends"]["name"] == "cup-0.3"
        assert (study / "dagger" / "cup-0.3" / "seed-0" / "round-1" / "run" / "last.pt").exists()
    table = (study / "results.md").read_text()
    assert "## DAgger: success against human minutes" in table and "| cup-0.3 | 0 | 1 |" in table
    assert (study / "dagger_vs_bc.png").exists()
    assert any(k.startswith("dagger-collect/") for k in results["stage_seconds"])
    again: list[str] = []
    experiment(config, say=again.append)  # everything done: nothing reruns, nothing is re-timed
    assert "    cup-0.3 seed 0 DAgger round 1/1: collection done" in again
    assert not any("collecting" in line for line in again)
    assert json.loads((study / "results.json").read_text())["dagger"] == results["dagger"]
    assert json.loads((study / "stages.json").read_text()) == results["stage_seconds"]


def test_a_study_with_members_deploys_each_seeds_ensemble_and_reuses_its_first_run(tmp_path: Path) -> None:
    """members = 2: member 0 is the single-run study's run (seed s), member 1 trains with seed s + 1000, and
    the seed deploys their ensemble; a rerun trains and joins nothing."""
    from demotape.trainer import Policy

    config = _config(tmp_path, "study", minutes=(0.3,), holdout_poses=None, overrides={**TINY, "members": 2})
    said: list[str] = []
    experiment(config, say=said.append)
    runs = tmp_path / "study" / "runs" / "cup-0.3"
    assert sorted(p.name for p in runs.iterdir()) == ["seed-0", "seed-0-member-1"]
    assert "3/5 training cup-0.3 seed 0 member 1 (seed 1000): 1 epochs at 96 px" in said
    ensemble = runs / "seed-0" / "ensemble.pt"
    members = Policy.load(ensemble).meta["members"]
    assert [m["seed"] for m in members] == [0, 1000]
    assert [m["source"] for m in members] == [str(runs / name / "last.pt") for name in ("seed-0", "seed-0-member-1")]
    report = json.loads((tmp_path / "study" / "deploy" / "cup-0.3" / "seed-0" / "poses" / "report.json").read_text())
    assert report["config"]["policy"] == str(ensemble)
    header = (tmp_path / "study" / "results.md").read_text()
    assert "an ensemble: the mean twist of 2 runs' last-epoch weights, trained with the seed and the seed + 1000" in (
        header
    )
    assert json.loads((tmp_path / "study" / "results.json").read_text())["settings"]["members"] == 2
    again: list[str] = []
    experiment(config, say=again.append)
    assert "3/5 training cup-0.3 seed 0 member 1 (seed 1000): done" in again
    assert "3/5 joining cup-0.3 seed 0's 2 members: done" in again


def test_a_members_study_refuses_a_run_of_another_shard_before_training(tmp_path: Path) -> None:
    """A finished member trained on another version of the shard would be refused at the join, after the
    other members trained: the study refuses it while planning, naming the run and what to do."""
    from demotape.trainer import checkpoint

    config = _config(tmp_path, "study", minutes=(0.3,), holdout_poses=None, overrides=TINY)
    experiment(config, say=lambda line: None)  # a single-run study: seed 0's run
    last = tmp_path / "study" / "runs" / "cup-0.3" / "seed-0" / "last.pt"
    data = checkpoint.load(last)
    stale = {**data["shard"], "manifest_sha256": "e08b" * 16, "content_sha256": "5b74" * 16}
    checkpoint.save(last, {**{k: v for k, v in data.items() if k not in ("format_version", "kind")}, "shard": stale})
    said: list[str] = []
    members = _config(tmp_path, "study", minutes=(0.3,), holdout_poses=None, overrides={**TINY, "members": 2})
    with pytest.raises(LabError, match=r"seed-0 was trained on another version of shard cup-0.3 \(5b745b745b74 vs"):
        experiment(members, say=said.append)
    assert not (last.parent.parent / "seed-0-member-1").exists()  # nothing trained
    assert not any(line.startswith("    epoch") for line in said)


def test_members_are_1_to_8_and_not_with_dagger(tmp_path: Path) -> None:
    with pytest.raises(LabError, match="members must be 1 to 8"):
        ExperimentConfig(tmp_path, overrides={"members": 0})
    with pytest.raises(LabError, match="a DAgger round warm-starts one run, not 2"):
        ExperimentConfig(tmp_path, overrides={"members": 2}, dagger=1)
