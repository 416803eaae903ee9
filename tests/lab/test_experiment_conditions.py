"""`experiment --conditions` at tiny size: success per condition set and condition in results.json and
results.md, a rerun that skips finished condition deployments, a study without conditions unchanged, and a bad
condition refused in one line before anything is written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from demotape.lab import ExperimentConfig, LabError, experiment

POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "side", "offset": [-0.06, 0.05, 0.04]}]'
TINY = {"epochs": 1, "base_width": 8, "image_size": 64}
CONDITIONS = (Path(__file__).parent.parent / "data" / "conditions" / "dim_and_busy.toml").read_text()


def _config(tmp_path: Path, name: str, **kwargs: Any) -> ExperimentConfig:
    poses = tmp_path / "poses.json"
    poses.write_text(POSES)
    base: dict[str, Any] = dict(
        minutes=(0.3,), holdout_minutes=(0.3,), holdout_poses=None, poses=poses, trials=1, timeout_s=1.0
    )
    base.update(kwargs)
    return ExperimentConfig(tmp_path / name, overrides=TINY, **base)


def _trial_files(study: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in sorted(study.glob("deploy/*/*/conditions-*/deploy-*.mcap"))}


def _measured(results: dict[str, Any], study: Path) -> str:
    """results.json without what differs between two runs of one study (wall times, loop rates, its directory
    in paths) and as the study would be without conditions (their parts left out)."""
    results = {k: v for k, v in results.items() if k not in ("condition_sets", "stage_seconds", "wall_clock_s")}
    results["trials"] = [t for t in results["trials"] if "condition_set" not in t]
    for row in results["rows"]:
        row.pop("conditions", None)
        for run in row["seeds"]:
            run.pop("conditions", None)
            for key in ("default", "holdout"):
                run.get(key, {}).pop("loop_hz_median", None)
    return json.dumps(results, indent=2).replace(str(study), "STUDY")


def test_experiment_reports_success_per_condition_and_a_rerun_skips_finished_deployments(tmp_path: Path) -> None:
    (tmp_path / "lab.toml").write_text(CONDITIONS)
    config = _config(tmp_path, "study", seeds=2, conditions=(str(tmp_path / "lab.toml"),))
    rows = experiment(config, say=lambda line: None)
    study = tmp_path / "study"
    (cell,) = rows[0]["conditions"].values()
    assert list(rows[0]["conditions"]) == ["lab"] and list(cell["per_condition"]) == ["dim", "busy"]
    assert [c["trials"] for c in cell["per_condition"].values()] == [4, 4]  # 2 poses x 1 trial x 2 seeds
    assert cell["overall"]["trials"] == 8 and rows[0]["default"]["trials"] == 4
    for c in (cell["overall"], *cell["per_condition"].values()):
        assert c["success_rate_min"] <= c["success_rate_mean"] <= c["success_rate_max"]
    assert [sorted(run["conditions"]["lab"]["per_condition"]) for run in rows[0]["seeds"]] == [["busy", "dim"]] * 2
    results = json.loads((study / "results.json").read_text())
    for row in rows:  # results.json holds the policies relative to the study
        row["seeds"] = [{**s, "policy": str(Path(s["policy"]).relative_to(study))} for s in row["seeds"]]
    assert results["rows"] == json.loads(json.dumps(rows))
    assert results["condition_sets"] == [
        {
            "name": "lab",
            "ref": "../lab.toml",  # the condition file, relative to the study
            "conditions": [
                {"name": "dim", "description": "the lights at 40%"},
                {"name": "busy", "description": "a distractor and a noisy camera"},
            ],
        }
    ]
    table = (study / "results.md").read_text()
    section = table.split("## Success under the condition set `lab`", 1)[1].split("## Where the time went")[0]
    assert "| training set | demo time (min) | unchanged scene | dim | busy | all conditions |" in section
    assert (
        "| cup-0.3 | 0.3 | " in section
        and "/8, 95% " in section  # every cell: pooled rate (k/8, its interval; the seeds' range)
        and "; seeds " in section
        and "| busy | a distractor and a noisy camera |" in section
    )
    report = json.loads((study / "deploy" / "cup-0.3" / "seed-1" / "conditions-lab" / "report.json").read_text())
    assert [c["condition"] for c in report["conditions"]] == ["dim", "busy"]
    # Every trial's outcome is in results.json: any cell recounts from them.
    kept = [t for t in results["trials"] if t["seed"] == 1 and t.get("condition_set") == "lab"]
    assert [(t["condition"], t["pose"], t["trial"]) for t in kept] == [
        (r["condition"], r["pose"], r["trial"]) for r in report["trials"]
    ]
    assert sum(t["success"] for t in kept if t["condition"] == "dim") == report["conditions"][0]["successes"]
    assert results["format_version"] == 2 and {t["poses"] for t in kept} == {"default"}
    assert "deploy/cup-0.3/seed-1/conditions-lab" in results["stage_seconds"]

    files = _trial_files(study)
    assert len(files) == 8
    said: list[str] = []
    experiment(config, say=said.append)
    assert "4/5 deploying cup-0.3 seed 0, poses poses under conditions lab: done" in said
    assert _trial_files(study) == files  # not one condition trial run again
    (study / "deploy" / "cup-0.3" / "seed-1" / "conditions-lab" / "report.json").unlink()
    again: list[str] = []
    experiment(config, say=again.append)
    assert "4/5 deploying cup-0.3 seed 1, poses poses: done" in again
    assert "4/5 deploying cup-0.3 seed 1, poses poses under conditions lab: 1 trials per pose and condition" in again
    rerun = _trial_files(study)
    assert {k: v for k, v in rerun.items() if "/seed-0/" in k} == {k: v for k, v in files.items() if "/seed-0/" in k}

    # The same study without conditions: its results.json is this one's without the condition parts.
    plain = _config(tmp_path, "plain", seeds=2)
    experiment(plain, say=lambda line: None)
    without = json.loads((tmp_path / "plain" / "results.json").read_text())
    assert "condition_sets" not in without and "conditions" not in without["rows"][0]
    assert _measured(results, study) == _measured(without, tmp_path / "plain")
    plain_md = (tmp_path / "plain" / "results.md").read_text()
    assert (
        "condition" not in plain_md
        and not (tmp_path / "plain" / "deploy" / "cup-0.3" / "seed-0" / "conditions-lab").exists()
    )


def test_an_unknown_condition_is_one_line_and_nothing_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from demotape.cli import main

    with pytest.raises(LabError, match="no condition set or condition 'foggy' for task cup") as err:
        experiment(_config(tmp_path, "study", conditions=("default", "foggy")), say=lambda line: None)
    assert "\n" not in str(err.value) and not (tmp_path / "study").exists()
    out = tmp_path / "cli"
    args = ["experiment", "--out", str(out), "--minutes", "0.3", "--conditions", "holdout,foggy"]
    assert main(args) == 2
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert len(err_lines) == 1 and "'foggy'" in err_lines[0] and not out.exists()


def test_two_condition_sets_of_one_name_are_refused(tmp_path: Path) -> None:
    with pytest.raises(LabError, match=r"conditions .* each set needs its own name"):
        ExperimentConfig(tmp_path, conditions=("a/lab.toml", "b/lab.toml"))
    with pytest.raises(LabError, match="must be a tuple of sets or files, got 'default'"):
        ExperimentConfig(tmp_path, conditions="default")  # type: ignore[arg-type]


def _condition_trials(study: Path) -> dict[str, Any]:
    """Every condition deployment's trials and results.md's condition tables, without paths and timings."""
    out: dict[str, Any] = {}
    for path in sorted(study.glob("deploy/*/seed-*/conditions-*/report.json")):
        report = json.loads(path.read_text())
        keys = ("condition", "pose", "trial", "success", "steps", "final_offset_m")
        out[str(path.relative_to(study))] = [tuple(t[k] for k in keys) for t in report["trials"]]
        files = sorted(p.name for p in path.parent.iterdir() if p.name not in ("report.json", "report.md"))
        assert files == sorted(Path(t["path"]).name for t in report["trials"]), f"{path.parent}: stray files"
    section = (study / "results.md").read_text().split("## Success under", 1)[1].split("## Where the time went")[0]
    out["table"] = section.splitlines()
    return out


@pytest.mark.parametrize("kind", ["local", "ray"])
def test_condition_deployments_on_workers_equal_those_run_here(tmp_path: Path, kind: str) -> None:
    """The condition trials travel to local worker processes and to Ray tasks; they run as they do here."""
    if kind == "ray":
        pytest.importorskip("ray")
    from demotape.lab import ExecutorConfig

    (tmp_path / "lab.toml").write_text(CONDITIONS)
    ref = (str(tmp_path / "lab.toml"),)
    experiment(_config(tmp_path, "here", conditions=ref), say=lambda line: None)
    there = tmp_path / "there"
    there.mkdir()
    for part in ("recordings", "shards"):  # the same recording and shards: their tasks are done
        shutil.copytree(tmp_path / "here" / part, there / part)
    executor = ExecutorConfig(workers=2) if kind == "local" else ExecutorConfig("ray", workers=2)
    experiment(_config(tmp_path, "there", conditions=ref, executor=executor), say=lambda line: None)
    here = _condition_trials(tmp_path / "here")
    assert len(here["deploy/cup-0.3/seed-0/conditions-lab/report.json"]) == 4  # 2 conditions x 2 poses x 1 trial
    assert here == _condition_trials(there)


def test_the_command_line_passes_the_sets_and_prints_success_per_set(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import demotape.lab
    from demotape.cli import main

    got: list[ExperimentConfig] = []
    cell = {"success_rate_mean": 0.5, "successes": 9, "trials": 18}
    row = {"name": "cup-16", "images": 10, "default": cell, "conditions": {"holdout": {"overall": cell}}}

    def fake(config: ExperimentConfig, say: Any) -> list[dict[str, Any]]:
        got.append(config)
        return [row]

    monkeypatch.setattr(demotape.lab, "experiment", fake)
    assert main(["experiment", "--out", str(tmp_path), "--conditions", "default, holdout"]) == 0
    assert got[0].conditions == ("default", "holdout")
    said = capsys.readouterr().out
    assert "cup-16: 10 images, success 9/18 (95% 29-71%), conditions holdout 9/18 (95% 29-71%)" in said
