"""Ensembles: runs of one recipe on one shard joined into one checkpoint whose policy twist is their mean, read,
run and exported as a run's model.pt is; members that do not belong together, and an ensemble where one run's
weights are needed, are refused with a line that says why."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from demotape.cli import main
from demotape.trainer import Policy, TrainerError, checkpoint, export_onnx, make_ensemble, train
from tests.trainer._tiny import tiny_config


@pytest.fixture(scope="module")
def runs(toy_shard: Path, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two tiny runs on the toy shard, seeds 0 and 1."""
    out = tmp_path_factory.mktemp("ensemble-runs")
    for seed in (0, 1):
        train(tiny_config(toy_shard, out / f"seed-{seed}", seed=seed, max_steps=3), say=lambda line: None)
    return [out / f"seed-{seed}" / "last.pt" for seed in (0, 1)]


def _images(n: int = 3) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (n, 90, 120, 3), dtype=np.uint8)


@pytest.mark.parametrize("runtime", ["torch", "onnxruntime"])
def test_an_ensembles_twist_is_its_members_mean(runs: list[Path], tmp_path: Path, runtime: str) -> None:
    out = make_ensemble(runs, tmp_path / "ensemble.pt")
    policy = Policy.load(out, runtime=runtime)
    a, b = (Policy.load(run, runtime="torch").batch(_images()) for run in runs)
    assert not np.allclose(a, b, atol=1e-4)  # two seeds: two policies
    np.testing.assert_allclose(policy.batch(_images()), (a + b) / 2, atol=2e-5)
    assert policy.runtime == runtime
    assert [m["seed"] for m in policy.meta["members"]] == [0, 1]
    assert [m["source"] for m in policy.meta["members"]] == [str(r) for r in runs]
    assert policy.meta["shard"] == Policy.load(runs[0]).meta["shard"]  # the first member's metadata
    data = torch.load(out, weights_only=True)
    assert data["kind"] == "demotape.policy-ensemble" and data["format_version"] == 1
    assert "optimizer" not in data["members"][0] and "state_dict" in data["members"][0]


def test_an_ensemble_exports_to_onnx_as_one_graph(runs: list[Path], tmp_path: Path) -> None:
    report = export_onnx(make_ensemble(runs, tmp_path / "ensemble.pt"), tmp_path / "ensemble.onnx")
    assert report.max_abs_diff <= 1e-4 and report.path.stat().st_size > 0


def test_members_must_be_runs_of_one_recipe_on_one_shard(runs: list[Path], tmp_path: Path) -> None:
    with pytest.raises(TrainerError, match="at least 2 member checkpoints, got 1"):
        make_ensemble(runs[:1], tmp_path / "one.pt")
    other = checkpoint.load(runs[1])
    for key, value, what in (
        ("model", {**other["model"], "hidden": 64}, r"architecture \(hidden 64 vs 32\)"),
        ("shard", {**other["shard"], "content_sha256": "0" * 64}, "in its shard"),
        ("task", {**other["task"], "digest": "123456789abc"}, "in its task"),
    ):
        changed = tmp_path / f"{key}.pt"
        kept = {k: v for k, v in other.items() if k not in ("format_version", "kind")}
        checkpoint.save(changed, {**kept, key: value})
        with pytest.raises(TrainerError, match=what):
            make_ensemble([runs[0], changed], tmp_path / "bad.pt")
    assert not (tmp_path / "bad.pt").exists()
    made = make_ensemble(runs, tmp_path / "ensemble.pt")
    with pytest.raises(TrainerError, match="is a policy ensemble"):
        make_ensemble([made, runs[0]], tmp_path / "nested.pt")  # an ensemble is not a member
    with pytest.raises(TrainerError, match="exists; pass --force"):
        make_ensemble(runs, made)
    assert make_ensemble(runs, made, force=True) == made


def test_members_join_across_a_re_slice_of_the_same_rows(runs: list[Path], tmp_path: Path) -> None:
    """The shard's identity is its content digest where both members have one, else the manifest hash (runs
    trained before checkpoints kept content_sha256)."""
    other = checkpoint.load(runs[1])
    kept = {k: v for k, v in other.items() if k not in ("format_version", "kind")}
    for shard, joins in (
        ({**other["shard"], "manifest_sha256": "0" * 64}, True),  # re-sliced: another manifest, the same rows
        ({**other["shard"], "content_sha256": "0" * 64}, False),
        ({k: v for k, v in other["shard"].items() if k != "content_sha256"}, True),  # an older run, same manifest
        ({"name": other["shard"]["name"], "manifest_sha256": "0" * 64}, False),
    ):
        changed = tmp_path / "changed.pt"
        checkpoint.save(changed, {**kept, "shard": shard})
        if joins:
            make_ensemble([runs[0], changed], tmp_path / "joined.pt", force=True)
        else:
            with pytest.raises(TrainerError, match="in its shard"):
                make_ensemble([runs[0], changed], tmp_path / "refused.pt")


def test_a_warm_start_from_an_ensemble_is_refused(runs: list[Path], toy_shard: Path, tmp_path: Path) -> None:
    made = make_ensemble(runs, tmp_path / "ensemble.pt")
    with pytest.raises(TrainerError, match=r"is a policy ensemble .*give one of its members' checkpoints"):
        train(tiny_config(toy_shard, tmp_path / "warm", init_from=made), say=lambda line: None)


def test_the_ensemble_command_writes_one_and_refuses_in_one_line(
    runs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ensemble.pt"
    assert main(["ensemble", *map(str, runs), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out) and Policy.load(out).meta["members"]
    assert main(["ensemble", *map(str, runs), "--out", str(out)]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("demotape ensemble: error:") and "exists; pass --force" in err and "\n" not in err
