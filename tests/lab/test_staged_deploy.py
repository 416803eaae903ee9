"""Deployment trials of a staged task (examples/tasks/stack.toml and a two-stage variant of it) driven by fixed
twists: the verdict, the per-stage times, where a failed trial stopped and why, the session's outcome, the
deploy report's stage tables, a study's per-stage table; and a task without stages reports as before."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from demotape._console import print_deploy
from demotape.lab import DeployConfig, ExperimentConfig, LabError, experiment, run_trial
from demotape.lab._deploy_report import _trial, finish
from demotape.lab._sim_trial import TrialResult
from demotape.lab._stage_report import stage_outcome
from demotape.lab._study_report import write_results
from demotape.lab.study import _row
from demotape.recorder.info import inspect_mcap
from demotape.robot import load_task
from demotape.robot.task.spec import StartPose, Task
from tests._tasks import view_stage

from .test_stage_judge import ABOVE, STACK, STACK_PATH, staged

# A view of the cube 8 cm nearer than the above-cube view (the [goal]'s): the camera's way down from the start.
NEARER = ABOVE + view_stage("nearer", 0.17, 0.14, 0.19, time_limit_s=10.0)
AT = StartPose("at-goal", (0.0, 0.0, 0.0))  # the flange at the [goal] view, the above-cube stage's
FAR = StartPose("far", (0.15, 0.0, 0.0))  # 15 cm across the view: no stage's goal holds


class _Fixed:
    """A policy that always asks for one camera-frame twist, trained (its metadata says) on `task`."""

    def __init__(self, task: Task, twist: list[float]) -> None:
        self.meta: dict[str, Any] = {"task": {"spec": task.to_dict()}}
        self._twist = np.array(twist, dtype=np.float64)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return self._twist


STILL = [0.0] * 6
DOWN = [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]  # along the view (the flange's z, down here) at 5 cm/s


def _config(out: Path, **kw: Any) -> DeployConfig:
    return DeployConfig(out / "unused.pt", out, **{"timeout_s": 10.0, "camera_size": 32, "trials": 2, **kw})


def _outcome(result: TrialResult) -> dict[str, Any]:
    return dict(json.loads(inspect_mcap(result.path)["metadata"]["demotape.summary"]["outcome"]))


def _stage_events(result: TrialResult) -> list[tuple[str, str]]:
    """The trial session's stage events, (kind, message), read back with the mcap reader."""
    with open(result.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        said = [json.loads(msg.data) for *_, msg in reader.iter_decoded_messages(topics=["/events"])]
    return [(e["kind"], e["message"]) for e in said if e["kind"].startswith("stage_")]


def test_a_camera_brought_down_through_both_views_succeeds_with_each_stage_timed(tmp_path: Path) -> None:
    task = staged(NEARER)
    result = run_trial(_config(tmp_path, stall_s=1.0), _Fixed(task, DOWN), AT, 0)
    assert result.success and result.stopped_at is None and result.stopped_by is None
    assert result.time_to_goal_s == pytest.approx(result.steps / 30) and result.stalled_s is None
    assert result.stages is not None and [s.name for s in result.stages] == ["above-cube", "nearer"]
    above, nearer = result.stages
    assert above.time_s is not None and nearer.time_s is not None
    assert above.reached and above.time_s == pytest.approx(5 / 30)  # held from the first tick: 6 ticks
    # 6 to 10 cm down at 5 cm/s (the start's noise: 1 cm), then its 6 ticks: the trial ends there.
    assert nearer.reached and 1.0 < nearer.time_s < 2.3
    assert above.time_s + nearer.time_s == pytest.approx((result.steps - 1) / 30)
    outcome = _outcome(result)
    assert outcome["success"] is True and "stopped_at" not in outcome
    assert outcome["stages"] == [s._asdict() for s in result.stages]
    assert _stage_events(result) == [  # as a recorded demo's, in the tick each happened
        ("stage_start", "above-cube"),
        ("stage_done", f"above-cube in {above.time_s:.3f} s"),
        ("stage_start", "nearer"),
        ("stage_done", f"nearer in {nearer.time_s:.3f} s"),
    ]


def test_an_arm_at_rest_stalls_at_the_stage_it_cannot_reach_and_without_the_rule_runs_out(tmp_path: Path) -> None:
    still = _Fixed(STACK, STILL)
    stalled = run_trial(_config(tmp_path / "a", stall_s=1.0), still, AT, 0)
    # above-cube ends at tick 6; at rest away from the lift's goal, the 30-tick window is full at tick 35.
    assert not stalled.success and stalled.steps == 35 and stalled.stalled_s == pytest.approx(35 / 30)
    assert (stalled.stopped_at, stalled.stopped_by) == ("lift", "stall")
    assert stalled.stages is not None and [s.reached for s in stalled.stages] == [True, False, False]
    assert stalled.stages[1].time_s is None
    outcome = _outcome(stalled)
    assert outcome["stopped_at"] == "lift" and outcome["stopped_by"] == "stall"
    assert [kind for kind, _ in _stage_events(stalled)] == ["stage_start", "stage_done", "stage_start", "stage_stopped"]
    assert _stage_events(stalled)[-1] == ("stage_stopped", "lift")
    timeout = run_trial(_config(tmp_path / "b", stall_s=None, timeout_s=2.0), still, AT, 0)
    assert timeout.steps == 60 and (timeout.stopped_at, timeout.stopped_by) == ("lift", "timeout")
    far = run_trial(_config(tmp_path / "c", stall_s=1.0), still, FAR, 0)
    assert far.steps == 30 and (far.stopped_at, far.stopped_by) == ("above-cube", "stall")
    assert far.stages is not None and not any(s.reached for s in far.stages)


def test_a_stage_past_its_time_limit_stops_the_trial_there(tmp_path: Path) -> None:
    task = staged(NEARER.replace("time_limit_s = 10.0", "time_limit_s = 1.0"))
    result = run_trial(_config(tmp_path, stall_s=None), _Fixed(task, STILL), AT, 0)
    assert result.steps == 37 and not result.success and result.stalled_s is None  # tick 6 + 31: over 1 s
    assert (result.stopped_at, result.stopped_by) == ("nearer", "time_limit")


Trials = tuple[DeployConfig, Task, list[TrialResult]]


@pytest.fixture(scope="module")
def trials(tmp_path_factory: pytest.TempPathFactory) -> Trials:
    """Three trials of the two-view task: one brought down to both views, one at rest at the first, one at
    rest away from both."""
    task = staged(NEARER)
    config = _config(tmp_path_factory.mktemp("deploy"), stall_s=1.0)
    results = [
        run_trial(config, _Fixed(task, STILL), AT, 1),
        run_trial(config, _Fixed(task, STILL), FAR, 0),
        run_trial(config, _Fixed(task, DOWN), AT, 0),
    ]
    return config, task, results


def test_the_deploy_report_gives_success_and_time_per_stage_and_where_failed_trials_stopped(trials: Trials) -> None:
    config, task, results = trials
    report = finish(config, task, [AT, FAR], results)
    assert [t["pose"] for t in report["trials"]] == ["at-goal", "at-goal", "far"]  # in pose, trial order
    above, nearer = report["stages"]
    assert above == {
        "stage": "above-cube",
        "kind": "view",
        "trials": 3,
        "successes": 2,
        "success_rate": pytest.approx(2 / 3),
        "interval_95": [0.2077, 0.9385],  # Wilson, 95%
        "median_time_s": pytest.approx(5 / 30),
    }
    success = results[2]
    assert success.success and success.stages is not None
    assert nearer["successes"] == 1 and nearer["median_time_s"] == pytest.approx(success.stages[1].time_s)
    assert report["overall"]["successes"] == 1 and report["overall"]["stalled"] == 2
    assert report["stopped_at"] == {
        "overall": {"above-cube": 1, "nearer": 1},
        "poses": {"at-goal": {"above-cube": 0, "nearer": 1}, "far": {"above-cube": 1, "nearer": 0}},
        "why": {"time_limit": 0, "stall": 2, "timeout": 0},
    }
    assert json.loads((config.out_dir / "report.json").read_text()) == json.loads(json.dumps(report))
    trial = report["trials"][1]
    assert trial["stopped_at"] == "nearer" and trial["stages"][0]["reached"] is True
    md = (config.out_dir / "report.md").read_text()
    assert md.startswith("# Deployment of task `stack-part`, stage by stage\n")
    assert "| above-cube | view | 2/3 | 67% (21-94%) | 0.2 s |" in md
    assert f"| nearer | view | 1/3 | 33% (6-79%) | {nearer['median_time_s']:.1f} s |" in md
    assert "| every stage | | 1/3 | 33% (6-79%) | |" in md
    assert "| at-goal | 1 | 0 | 1 |\n| far | 1 | 1 | 0 |\n| all | 2 | 1 | 1 |" in md
    assert "Stopped by: a stage's time limit 0, the stall rule 2, the trial's timeout 0." in md


def test_deploy_prints_the_stage_table(trials: Trials, capsys: pytest.CaptureFixture[str]) -> None:
    config, task, results = trials
    report = finish(config, task, [AT, FAR], results)
    print_deploy(report)
    lines = [" ".join(line.replace("│", " ").split()) for line in capsys.readouterr().out.splitlines()]
    nearer = report["stages"][1]["median_time_s"]
    assert (
        "above-cube view 2 of 3 67% 21-94% 0.2 1" in lines and f"nearer view 1 of 3 33% 6-79% {nearer:.1f} 1" in lines
    )
    assert "failed trials stopped: 2 by stall" in lines


def test_a_study_of_a_staged_task_tables_success_per_stage_per_shard(trials: Trials, tmp_path: Path) -> None:
    config, task, results = trials
    config = replace(config, out_dir=tmp_path / "deploy")
    config.out_dir.mkdir()
    seed0 = finish(config, task, [AT, FAR], results)
    seed1 = finish(config, task, [AT, FAR], results[:2])  # no success: nearer 0 of 2
    runs: list[dict[str, Any]] = [
        {"seed": s, "policy": "p.pt", "default": r["overall"], "stages": {"default": stage_outcome(r)}}
        for s, r in ((0, seed0), (1, seed1))
    ]
    runs[0].update(holdout=seed1["overall"])  # one seed deployed from the held-out poses too
    runs[0]["stages"]["holdout"] = stage_outcome(seed1)
    row = _row(tmp_path / "shards" / "stack-part-4", 4.0, runs)
    assert row["stages"]["default"]["nearer"] == {
        "successes": 1,
        "trials": 5,
        "success_rate_mean": pytest.approx(1 / 6),
        "interval_95": [0.0362, 0.6245],  # the seeds' trials pooled: 1 of 5
        "success_rate_min": 0.0,
        "success_rate_max": pytest.approx(1 / 3),
    }
    study = tmp_path / "study"
    study.mkdir()
    write_results(ExperimentConfig(study, task="cup", minutes=(4.0,)), [row], {"record": 1.0})
    md = (study / "results.md").read_text()
    assert "| training set | demo time (min) | poses | above-cube | nearer | every stage |" in md
    assert (
        # Pooled over the seeds (3 of 5 is 60%; the mean of the seeds' 50% and 67% would be 58%), its Wilson
        # interval, and the seeds' range.
        "| stack-part-4 | 4 | default | 60% (3/5, 95% 23-88%; seeds 50-67%) | 20% (1/5, 95% 4-62%; seeds 0-33%) "
        "| 20% (1/5, 95% 4-62%; seeds 0-33%) |\n"
        "| stack-part-4 | 4 | held-out | 50% (1/2, 95% 9-91%; seeds 50%) | 0% (0/2, 95% 0-66%; seeds 0%) "
        "| 0% (0/2, 95% 0-66%; seeds 0%) |\n"
    ) in md
    saved = json.loads((study / "results.json").read_text())
    assert saved["rows"][0]["stages"] == json.loads(json.dumps(row["stages"]))


def test_a_task_without_stages_reports_as_before_and_teacher_takeover_refuses_a_staged_one(tmp_path: Path) -> None:
    cup = load_task("cup")
    result = run_trial(_config(tmp_path / "cup", stall_s=1.0), _Fixed(cup, STILL), FAR, 0)
    assert result.stages is None and result.stopped_at is None and result.stopped_by is None
    assert not {"stages", "stopped_at", "stopped_by"} & set(_trial(result)) & set(_outcome(result))
    report = finish(_config(tmp_path / "cup"), cup, [FAR], [result])
    assert not {"stages", "stopped_at"} & set(report) and not (tmp_path / "cup" / "report.md").exists()
    refusal = r"^--takeover teacher \(and DAgger\) cannot serve task 'stack'.*\[\[stage\]\]s"
    with pytest.raises(LabError, match=refusal):
        run_trial(_config(tmp_path / "t", takeover="teacher"), _Fixed(STACK, STILL), AT, 0)
    study = ExperimentConfig(tmp_path / "study", task=str(STACK_PATH), minutes=(4.0,), dagger=1)
    with pytest.raises(LabError, match=refusal):
        experiment(study, say=lambda line: None)
    assert not study.out_dir.exists()  # refused before anything was recorded
