"""`demotape compare`: trials paired by key, refusals that name the first difference, the bootstrap's coverage on
simulated studies, the count-level fallback on the committed shelf studies, and the CLI's --json and exit code."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from demotape.cli import main
from demotape.lab._bootstrap import count_replicates, paired_replicates, percentile_interval
from demotape.lab.compare import A_BETTER, B_BETTER, NO_DIFFERENCE, Pairs, compare
from demotape.lab.config import CompareConfig
from demotape.lab.errors import LabError

RESULTS = Path(__file__).parents[2] / "docs" / "results"
POSES = ("close-1", "close-2", "far-1")


def _report(out: Path, successes: list[bool], seed: int = 0, trials: int = 2, **config: Any) -> Path:
    """A deploy run's report.json with one outcome per (pose, trial), in POSES x trials order."""
    rows = [
        {"pose": pose, "trial": t, "success": ok, "final_offset_m": 0.01 if ok else 0.08,
         "time_to_goal_s": 3.0 if ok else None}
        for (pose, t), ok in zip([(p, t) for p in POSES for t in range(trials)], successes, strict=True)
    ]  # fmt: skip
    settings = {"seed": seed, "trials": trials, "poses": None, "timeout_s": None, "stall_s": 5.0, "task": "shelf"}
    report = {
        "format_version": 1,
        "kind": "demotape.deploy",
        "config": {**settings, "conditions": None, **config},
        "task": {"name": config.get("task", "shelf"), "digest": "0"},
        "trials": rows,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report))
    return out


def _study(out: Path, outcomes: dict[tuple[int, str], list[bool]], trials: int = 2) -> Path:
    """A study (results.json format 2) of shard shelf-16 whose (seed, pose set) has the outcomes given."""
    rows = [
        {"shard": "shelf-16", "seed": seed, "poses": poses, "condition": None, "pose": p, "trial": t, "success": ok,
         "final_offset_m": 0.02, "time_to_goal_s": 2.0 if ok else None}
        for (seed, poses), oks in outcomes.items()
        for (p, t), ok in zip([(p, t) for p in POSES for t in range(trials)], oks, strict=True)
    ]  # fmt: skip
    results = {
        "format_version": 2,
        "task": "shelf",
        "seeds": sorted({s for s, _ in outcomes}),
        "trials_per_pose": trials,
        "stall_s": 5.0,
        "rows": [{"name": "shelf-16", "minutes": 16.0, "seeds": []}],
        "trials": rows,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results))
    return out


def test_the_committed_shelf_rerun_shows_no_difference_from_counts_alone() -> None:
    """53/54 against 50/54 on the default poses (the rerun of the same recipe): not a difference."""
    got = compare(CompareConfig(RESULTS / "tasks/shelf", RESULTS / "tasks/shelf-rerun", poses="default"))
    o = got.overall
    assert (o.a.successes, o.a.trials, o.b.successes, o.b.trials) == (53, 54, 50, 54)
    assert not got.paired and o.pairs is None and o.mcnemar_p is None
    assert o.verdict == NO_DIFFERENCE and o.low < 0 < o.high and o.more_trials and o.more_trials > 0
    assert (
        o.sentence.startswith("no difference shown; about ") and "would show a difference of 5.6 points" in o.sentence
    )
    assert any("per-trial outcomes were not kept" in n for n in got.notes)
    pooled = compare(CompareConfig(RESULTS / "tasks/shelf", RESULTS / "tasks/shelf-rerun"))
    assert pooled.overall.verdict == NO_DIFFERENCE and pooled.overall.a.trials == 108
    assert pooled.deployments == ("shelf-16 default poses", "shelf-16 holdout poses")


def test_a_clearly_better_study_is_said_to_be_better(tmp_path: Path) -> None:
    worse = {(s, poses): [k % 3 != 0 for k in range(6)] for s in range(3) for poses in ("default", "holdout")}
    better = {key: [True] * 6 for key in worse}
    a, b = _study(tmp_path / "a", worse), _study(tmp_path / "b", better)
    got = compare(CompareConfig(a, b))
    o = got.overall
    assert got.paired and o.pairs is not None
    assert (o.pairs.both, o.pairs.only_a, o.pairs.only_b, o.pairs.neither) == (24, 0, 12, 0)
    assert o.mcnemar_p == pytest.approx(2 / 2**12)
    assert o.verdict == B_BETTER and o.low > 0 and o.sentence.startswith("B is better: +33.3 points")
    assert o.a.time_to_goal_s == 2.0 and o.a.final_offset_m == pytest.approx(0.02)
    assert compare(CompareConfig(b, a)).overall.verdict == A_BETTER


def test_paired_deploy_runs_give_the_table_and_mcnemar(tmp_path: Path) -> None:
    a = _report(tmp_path / "a", [True, False, True, True, False, False])
    b = _report(tmp_path / "b", [True, True, False, True, True, False])
    o = compare(CompareConfig(a / "report.json", b)).overall
    assert o.pairs is not None and (o.pairs.both, o.pairs.only_a, o.pairs.only_b, o.pairs.neither) == (2, 1, 2, 1)
    assert o.mcnemar_p == 1.0 and o.verdict == NO_DIFFERENCE and o.difference == pytest.approx(1 / 6)
    assert o.a.final_offset_m == pytest.approx((3 * 0.01 + 3 * 0.08) / 6) and o.b.time_to_goal_s == 3.0
    same = compare(CompareConfig(a, a)).overall  # no difference observed: sized for --detect
    assert same.difference == 0 and same.size_for == 0.05 and "difference of 5 points" in same.sentence


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"seed": 1}, "A has seed 0, default poses, pose close-1, trial 0; B does not"),
        ({"trials": 1}, "A ran trials 2 and B trials 1"),
        ({"stall_s": None}, "A ran stall_s 5.0 and B stall_s None"),
        ({"task": "mug"}, "A ran task shelf and B task mug"),
        ({"poses": "holdout"}, "A and B have no deployment in common: A has default poses; B has holdout poses"),
    ],
)
def test_runs_not_on_the_same_trials_are_refused_naming_the_difference(
    tmp_path: Path, change: dict[str, Any], message: str
) -> None:
    a = _report(tmp_path / "a", [True] * 6)
    b = _report(tmp_path / "b", [True] * (3 if change.get("trials") == 1 else 6), **change)
    with pytest.raises(LabError, match=message.replace("(", r"\(")):
        compare(CompareConfig(a, b))


def test_a_trial_one_study_lacks_is_named(tmp_path: Path) -> None:
    a = _study(tmp_path / "a", {(0, "default"): [True] * 6, (2, "holdout"): [True] * 6})
    results = json.loads((a / "results.json").read_text())
    results["trials"] = [t for t in results["trials"] if (t["seed"], t["pose"], t["trial"]) != (2, "far-1", 1)]
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "results.json").write_text(json.dumps(results))
    with pytest.raises(LabError, match="A has seed 2, shelf-16, holdout poses, pose far-1, trial 1; B does not"):
        compare(CompareConfig(a, tmp_path / "b"))
    with pytest.raises(LabError, match="A has no 8-minute shard; it has shelf-16 default poses"):
        compare(CompareConfig(a, tmp_path / "b", minutes=8))


def _simulated_pairs(rng: np.random.Generator, studies: int, seeds: int, trials: int, seed_spread: float) -> tuple:
    """Paired Bernoulli studies: A succeeds with 0.7 and B with 0.8 (true difference 0.1), each training seed
    moving both by up to `seed_spread` and B by up to as much again; half the pairs share their trial's luck."""
    u = rng.uniform(-seed_spread, seed_spread, (studies, seeds, 1))
    v = rng.uniform(-seed_spread, seed_spread, (studies, seeds, 1))
    luck, own = rng.random((studies, seeds, trials)), rng.random((studies, seeds, trials))
    a = luck < 0.7 + u
    b = np.where(rng.random((studies, seeds, trials)) < 0.5, luck, own) < 0.8 + u + v
    return a, b


@pytest.mark.parametrize(("seeds", "trials", "seed_spread"), [(3, 18, 0.0), (3, 36, 0.05), (1, 54, 0.0)])
def test_the_paired_bootstrap_covers_the_true_difference_95_percent_of_the_time(
    seeds: int, trials: int, seed_spread: float
) -> None:
    """Over 1,000 simulated pairs of studies shaped as demotape runs them (3 seeds x 18 trials; seeds that differ
    about as much as their trials' noise), about 95% of the intervals cover the true difference."""
    a, b = _simulated_pairs(np.random.default_rng(7), 1000, seeds, trials, seed_spread)
    reps = paired_replicates((a & ~b).sum(-1), (b & ~a).sum(-1), np.full((1000, seeds), trials), 500, seed=1)
    lo, hi = percentile_interval(reps, 0.95)
    assert 0.93 <= np.mean((lo <= 0.1) & (hi >= 0.1)) <= 0.97


def test_the_count_bootstrap_covers_at_least_as_often_as_it_should() -> None:
    """Counts alone cannot use the pairing: their interval covers independent trials about 95% of the time, and
    paired ones (whose shared luck it cannot see) more often, never less."""
    rng = np.random.default_rng(8)
    for shared, low, high in ((0.0, 0.93, 0.97), (0.5, 0.95, 1.0)):
        a, b = _simulated_pairs(rng, 1000, 3, 18, 0.0)
        if not shared:
            b = rng.random(b.shape) < 0.8
        n = np.full((1000, 3, 1), 18)
        reps = count_replicates(a.sum(-1)[..., None], n, b.sum(-1)[..., None], n, 500, seed=2)
        lo, hi = percentile_interval(reps, 0.95)
        assert low <= np.mean((lo <= 0.1) & (hi >= 0.1)) <= high


def test_the_bootstrap_is_reproducible_and_one_seed_is_the_trials_alone() -> None:
    args = (np.array([2, 1, 3]), np.array([5, 6, 4]), np.array([18, 18, 18]))
    assert np.array_equal(paired_replicates(*args, 200, seed=3), paired_replicates(*args, 200, seed=3))
    one = paired_replicates(np.array([2]), np.array([5]), np.array([18]), 2000, seed=3)
    assert abs(one.std() - np.sqrt((7 / 18 - (3 / 18) ** 2) / 17)) < 0.01


def test_compare_json_through_the_cli_and_exit_0_without_a_difference(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _report(tmp_path / "a", [True, False, True, True, False, False])
    b = _report(tmp_path / "b", [True, True, False, True, True, False])
    assert main(["compare", str(a), str(b), "--json", "--seed", "4"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["overall"]["verdict"] == NO_DIFFERENCE and got["overall"]["pairs"]["only_b"] == 2
    assert got["seed"] == 4 and got["task"] == "shelf" and got["paired"] is True
    assert main(["compare", str(a), str(b)]) == 0
    printed = capsys.readouterr().out
    assert "only A" in printed and printed.strip().splitlines()[-1].startswith("no difference shown")
    c = _report(tmp_path / "c", [True] * 6, seed=1)
    assert main(["compare", str(a), str(c)]) == 2
    assert "A has seed 0, default poses, pose close-1, trial 0; B does not" in capsys.readouterr().err


def test_a_few_discordant_pairs_or_a_perfect_side_are_not_a_difference(tmp_path: Path) -> None:
    """4 pairs only A won, none only B: the bootstrap alone leaves out 0, McNemar's p is 0.125, so no verdict. From
    counts, 108/108 against 104/108 (Fisher's p 0.12) is no verdict either: a perfect side may fail next time."""
    a = _report(tmp_path / "a", [True] * 30, trials=10)
    b = _report(tmp_path / "b", [k >= 4 for k in range(30)], trials=10)
    o = compare(CompareConfig(a, b)).overall
    assert o.high < 0 and o.mcnemar_p == pytest.approx(0.125) and o.verdict == NO_DIFFERENCE
    for name, successes in (("a", [18] * 6), ("b", [17, 17, 18, 17, 17, 18])):
        seeds = [
            {"seed": s, "default": {"successes": successes[2 * s], "trials": 18},
             "holdout": {"successes": successes[2 * s + 1], "trials": 18}}
            for s in range(3)
        ]  # fmt: skip
        study = {"task": "shelf", "trials_per_pose": 2, "rows": [{"name": "shelf-16", "minutes": 16, "seeds": seeds}]}
        (tmp_path / f"{name}-counts").mkdir()
        (tmp_path / f"{name}-counts" / "results.json").write_text(json.dumps(study))
    o = compare(CompareConfig(tmp_path / "a-counts", tmp_path / "b-counts")).overall
    assert (o.a.successes, o.b.successes, o.a.trials) == (108, 104, 108) and o.verdict == NO_DIFFERENCE


def test_a_study_without_format_2_pairs_from_its_deploy_folder(tmp_path: Path) -> None:
    """A study that kept its deploy/ reports is paired trial by trial, its seed and shard read off the folders."""
    for name, outcomes in (("a", [True, False] * 3), ("b", [True] * 6)):
        study = tmp_path / name
        for seed in (0, 1):
            _report(study / "deploy" / "shelf-16" / f"seed-{seed}" / "default", outcomes, seed=seed)
        rows = [{"name": "shelf-16", "minutes": 16.0, "seeds": []}]
        (study / "results.json").write_text(json.dumps({"task": "shelf", "trials_per_pose": 2, "rows": rows}))
    got = compare(CompareConfig(tmp_path / "a", tmp_path / "b"))
    assert got.paired and got.deployments == ("shelf-16 default poses",)
    assert got.overall.pairs == Pairs(both=6, only_a=0, only_b=6, neither=0) and got.overall.seeds == 2


def test_seeds_compares_a_screen_with_its_pair_and_still_refuses_a_seed_one_side_lacks(tmp_path: Path) -> None:
    """A screen stopped after seed 0 against a 3-seed study is refused as it is (other trials) and compared, with
    `seeds`, on seed 0's trials alone; a seed either side lacks is named."""
    full = _study(tmp_path / "a", {(s, "default"): [True] * 6 for s in range(3)})
    screen = _study(tmp_path / "b", {(0, "default"): [True, False] * 3})
    with pytest.raises(LabError, match="A has seed 1, shelf-16, default poses, pose close-1, trial 0; B does not"):
        compare(CompareConfig(full, screen))
    got = compare(CompareConfig(full, screen, seeds=(0,)))
    assert got.overall.seeds == 1 and (got.overall.a.trials, got.overall.b.successes) == (6, 3)
    with pytest.raises(LabError, match="B has no training seed 1; it has seeds 0"):
        compare(CompareConfig(full, screen, seeds=(0, 1)))
    with pytest.raises(LabError, match=r"CompareConfig\.seeds must name one or more distinct seeds"):
        CompareConfig(full, screen, seeds=(0, 0))
    counts = compare(CompareConfig(RESULTS / "tasks/shelf", RESULTS / "tasks/shelf-epochs30", seeds=(0,)))
    assert (counts.overall.a.successes, counts.overall.b.successes, counts.overall.a.trials) == (36, 34, 36)
    assert main(["compare", str(full), str(screen), "--seeds", "0", "--json"]) == 0


def test_two_tasks_pair_only_when_asked_and_then_by_demo_minutes(tmp_path: Path) -> None:
    """The clean task's policy against its varied version's: refused as two tasks, paired with other_task, the
    shards (shelf-16, shelf-varied-16) matched by their minutes."""
    clean = _study(tmp_path / "clean", {(0, "default"): [True, False, False, False, True, False]})
    varied = _study(tmp_path / "varied", {(0, "default"): [True, True, True, True, True, False]})
    results = json.loads((varied / "results.json").read_text())
    results["task"] = "shelf-varied"
    results["rows"][0]["name"] = "shelf-varied-16"
    results["trials"] = [{**t, "shard": "shelf-varied-16"} for t in results["trials"]]
    (varied / "results.json").write_text(json.dumps(results))
    with pytest.raises(LabError, match=r"A ran task shelf and B task shelf-varied: .* \(--other-task"):
        compare(CompareConfig(clean, varied))
    got = compare(CompareConfig(clean, varied, other_task=True))
    assert got.paired and got.overall.pairs == Pairs(both=2, only_a=0, only_b=3, neither=1)
    assert got.deployments == ("16 min default poses",) and any("--other-task" in n for n in got.notes)
    assert compare(CompareConfig(clean, varied, other_task=True, minutes=16.0)).overall.pairs == got.overall.pairs
