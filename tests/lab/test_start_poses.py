"""Every deployment start has a joint solution under its trial's noise, checked before anything runs: a study
used to train for 40 minutes and then stop at its first deployment (the shelf's far-3 under seed 2's noise)."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.cli import main
from demotape.lab._sim_trial import trial_jitter, unreachable_starts
from demotape.robot.task.load import builtin_names, builtin_text, load_task

# The shelf's far-3 before it moved nearer the crate: trial 0 of deploy seed 2 had no joint solution.
OLD_SHELF = builtin_text("shelf").replace("offset = [0.1, -0.1, 0.06]", "offset = [0.1, -0.1, 0.12]", 1)


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_start_is_reachable_under_the_noise_of_the_study_seeds(name: str) -> None:
    task = load_task(name)
    for poses in task.poses.values():
        assert unreachable_starts(task, list(poses), seed=0, trials=2) == []
        for seed in (1, 2):
            assert unreachable_starts(task, list(poses), seed=seed, trials=2) == [], (name, seed)


def test_the_trial_noise_is_seeded_by_seed_pose_and_trial() -> None:
    a = trial_jitter(2, "far-3", 0)
    assert (a == trial_jitter(2, "far-3", 0)).all() and not (a == trial_jitter(2, "far-3", 1)).any()
    assert not (a == trial_jitter(1, "far-3", 0)).any() and not (a == trial_jitter(2, "far-4", 0)).any()


def test_an_unreachable_start_stops_the_study_before_it_records(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "shelf-old.toml"
    spec.write_text(OLD_SHELF.replace('name = "shelf"', 'name = "shelf-old"', 1))
    out = tmp_path / "study"
    code = main(["experiment", "--task", str(spec), "--out", str(out), "--minutes", "16", "--seeds", "3"])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert "start pose far-3, trial 0 (deploy seed 2): no joint solution reaches position" in err
    assert "nothing was run" in err and len(err.strip().splitlines()) == 1
