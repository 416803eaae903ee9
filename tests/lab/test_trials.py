"""Deployment trials as executor tasks: a trial's `TrialSpec` travels to a worker pickled, the policy it deploys
(the result of a training task) beside it."""

from __future__ import annotations

import pickle
from pathlib import Path

from demotape.lab import DeployConfig
from demotape.lab._trials import TrialSpec, trial_spec, trial_tasks
from demotape.lab.conditions import load_conditions
from demotape.lab.executor.jobs import Need
from demotape.robot import load_task


def test_a_trial_spec_pickles_with_its_config_pose_and_condition(tmp_path: Path) -> None:
    task = load_task("cup")
    config = DeployConfig(tmp_path / "model.pt", tmp_path / "out", trials=2, poses="holdout", conditions="dim")
    (dim,) = load_conditions("dim", task)
    spec = TrialSpec(config=config, pose=task.pose_set("holdout")[3], trial=1, condition=dim)
    again = pickle.loads(pickle.dumps(spec))
    assert again == spec and again.pose.name == "hold-close-4" and again.condition is not None
    assert again.condition.scene == dim.scene


def test_trial_tasks_carry_a_spec_each_and_wait_for_the_policy_they_deploy(tmp_path: Path) -> None:
    config = DeployConfig(tmp_path / "model.pt", tmp_path / "out", trials=2)
    poses = load_task("cup").pose_set("default")[:2]
    *trials, report = trial_tasks(config, poses, "deploy/cup-4/seed-0/default", 1, Need("train/cup-4/seed-0"))
    specs = [trial_spec(t) for t in trials]
    assert [(s.pose.name, s.trial) for s in specs] == [(p.name, k) for p in poses for k in range(2)]
    assert all(s.config == config and s.condition is None for s in specs)
    assert trials[1].key == "deploy/cup-4/seed-0/default/close-1/1"
    assert all(t.needs() == ["train/cup-4/seed-0"] for t in trials)
    assert report.needs() == [t.key for t in trials]
    assert pickle.loads(pickle.dumps(trials[0].args)) == trials[0].args
