"""Training end to end on a tiny shard: run files, falling loss, seeded repeatability, resume, DDP."""

from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from demotape.trainer import Policy, TrainerError, train
from tests.trainer._tiny import tiny_config as _config

TIMING = {"epoch_seconds", "data_wait_fraction"}


def _metrics(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.read_text().splitlines()))


def _losses(rows: list[dict[str, float]]) -> list[dict[str, float]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_a_tiny_shard_trains_end_to_end(toy_shard: Path, tmp_path: Path) -> None:
    said: list[str] = []
    result = train(_config(toy_shard, tmp_path / "run"), say=said.append)
    run = tmp_path / "run"
    assert sorted(p.name for p in run.iterdir()) == ["last.pt", "loss_curve.png", "metrics.csv", "model.pt"]
    assert (run / "loss_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = _metrics(run / "metrics.csv")
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert {"train_loss", "val_loss", "val_mae_vx", "val_mae_wz", "lr", "data_wait_fraction"} <= set(rows[0])
    assert said == ["training from scratch: no --pretrained ImageNet weights given"]
    policy = Policy.load(run / "model.pt")
    assert policy.meta["epoch"] == result.best_epoch
    assert policy.meta["shard"]["name"] == "toy-1"
    twist = policy(np.zeros((100, 80, 3), np.uint8))
    assert twist.shape == (6,) and twist.dtype == np.float64 and np.isfinite(twist).all()


def test_loss_falls_on_a_learnable_target(toy_shard: Path, tmp_path: Path) -> None:
    result = train(_config(toy_shard, tmp_path / "run", epochs=10), say=lambda line: None)
    first, last = result.metrics[0]["train_loss"], result.metrics[-1]["train_loss"]
    assert last < 0.4 * first, (first, last)
    assert result.metrics[-1]["val_mae_vx"] < 0.2  # vx spans [-0.5, 0.5]


def test_the_fast_presets_options_train_and_save_group_scales(toy_shard: Path, tmp_path: Path) -> None:
    """bf16 autocast, channels-last, the image cache, quarter turns, stride 16 and group scales together."""
    from demotape.dataset import Shard
    from demotape.trainer import checkpoint
    from demotape.trainer.train import target_scale

    config = _config(
        toy_shard,
        tmp_path / "run",
        epochs=3,
        precision="bf16",
        cache_images=True,
        rotate90=True,
        output_stride=16,
        target_scale="group",
    )
    result = train(config, say=lambda line: None)
    assert all(np.isfinite(r["train_loss"]) for r in result.metrics)
    assert result.metrics[-1]["train_loss"] < result.metrics[0]["train_loss"]
    saved = checkpoint.load(tmp_path / "run" / "last.pt")
    std = Shard(toy_shard).manifest["twist"]["std"]
    lin, ang = np.sqrt(np.mean(np.square(std[:3]))), np.sqrt(np.mean(np.square(std[3:])))
    np.testing.assert_allclose(saved["twist_std"], [lin] * 3 + [ang] * 3)
    assert target_scale(std, "axis") == std
    assert saved["model"]["output_stride"] == 16
    assert Policy.load(tmp_path / "run" / "last.pt")(np.zeros((64, 64, 3), np.uint8)).shape == (6,)
    with pytest.raises(TrainerError, match="precision must be one of fp32, bf16"):
        _config(toy_shard, tmp_path / "x", precision="fp16")
    with pytest.raises(TrainerError, match="target_scale must be one of axis, group"):
        _config(toy_shard, tmp_path / "x", target_scale="unit")


def test_same_seed_same_metrics(toy_shard: Path, tmp_path: Path) -> None:
    a = train(_config(toy_shard, tmp_path / "a", seed=5), say=lambda line: None)
    b = train(_config(toy_shard, tmp_path / "b", seed=5), say=lambda line: None)
    c = train(_config(toy_shard, tmp_path / "c", seed=6), say=lambda line: None)
    assert _losses(a.metrics) == _losses(b.metrics)
    assert _losses(a.metrics) != _losses(c.metrics)


def test_resume_after_an_interrupt_continues_as_if_uninterrupted(toy_shard: Path, tmp_path: Path) -> None:
    full = train(_config(toy_shard, tmp_path / "full", epochs=4), say=lambda line: None)

    def interrupt(stage: str, done: int, total: int) -> None:
        if stage.startswith("epoch 3/") and done == 2:
            raise KeyboardInterrupt  # killed in the middle of epoch 3

    with pytest.raises(KeyboardInterrupt):
        train(_config(toy_shard, tmp_path / "cut", epochs=4), progress=interrupt, say=lambda line: None)
    assert len(_metrics(tmp_path / "cut" / "metrics.csv")) == 2  # lost only epoch 3
    resumed = train(_config(toy_shard, tmp_path / "cut", epochs=4, resume=True), say=lambda line: None)
    assert _losses(resumed.metrics) == _losses(full.metrics)


def test_a_warm_start_begins_where_its_checkpoint_ended(toy_shard: Path, tmp_path: Path) -> None:
    """init_from: the new run's first epoch starts from the checkpoint's weights (its loss is the checkpoint's
    level, far below a fresh start's), its optimizer fresh; a checkpoint of another model is refused."""
    first = train(_config(toy_shard, tmp_path / "first", epochs=4), say=lambda line: None)
    said: list[str] = []
    start = tmp_path / "first" / "last.pt"
    warm = train(_config(toy_shard, tmp_path / "warm", epochs=1, init_from=start), say=said.append)
    cold = train(_config(toy_shard, tmp_path / "cold", epochs=1), say=lambda line: None)
    assert warm.metrics[0]["train_loss"] < 0.5 * cold.metrics[0]["train_loss"]
    assert warm.metrics[0]["train_loss"] < 0.5 * first.metrics[0]["train_loss"]  # not a fresh start
    assert said == [f"starting from {tmp_path / 'first' / 'last.pt'} (epoch 4 of its run)"]
    assert Policy.load(tmp_path / "warm" / "model.pt").meta["train"]["init_from"] == str(tmp_path / "first" / "last.pt")
    with pytest.raises(TrainerError, match="a warm start needs the same architecture and image size"):
        train(_config(toy_shard, tmp_path / "other", hidden=16, init_from=tmp_path / "first" / "last.pt"), say=print)
    assert not (tmp_path / "other").exists()
    with pytest.raises(TrainerError, match="a warm start needs the same architecture"):
        train(_config(toy_shard, tmp_path / "normed", input_norm="image", init_from=start), say=print)
    # a checkpoint from before input_norm existed is a "fixed" one
    state = torch.load(start, weights_only=False)
    del state["model"]["input_norm"]
    torch.save(state, tmp_path / "old.pt")
    train(_config(toy_shard, tmp_path / "from-old", epochs=1, init_from=tmp_path / "old.pt"), say=lambda line: None)
    with pytest.raises(TrainerError, match="leave --pretrained out"):
        _config(toy_shard, tmp_path / "x", init_from=tmp_path / "first" / "last.pt", pretrained=tmp_path / "w.pth")


def test_an_existing_run_needs_resume_or_force(toy_shard: Path, tmp_path: Path) -> None:
    train(_config(toy_shard, tmp_path / "run", epochs=1), say=lambda line: None)
    with pytest.raises(TrainerError, match="--resume to continue it or --force"):
        train(_config(toy_shard, tmp_path / "run", epochs=1), say=lambda line: None)
    with pytest.raises(TrainerError, match="does not exist"):
        train(_config(toy_shard, tmp_path / "other", epochs=1, resume=True), say=lambda line: None)
    train(_config(toy_shard, tmp_path / "run", epochs=1, force=True), say=lambda line: None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_torchrun_trains_data_parallel_with_gloo(toy_shard: Path, tmp_path: Path) -> None:
    out = tmp_path / "ddp"
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc-per-node",
        "2",
        "--master-addr",
        "127.0.0.1",
        "--master-port",
        str(_free_port()),
        "-m",
        "demotape",
        "train",
        str(toy_shard),
        "--out",
        str(out),
        "--epochs",
        "1",
        "--image-size",
        "64",
        "--batch-size",
        "8",
        "--device",
        "cpu",
        "--quiet",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = _metrics(out / "metrics.csv")
    assert len(rows) == 1
    # Each of the 2 ranks saw half the training rows.
    train_rows = Policy.load(out / "model.pt").meta["train"]
    assert train_rows["batch_size"] == 8
    assert int(rows[0]["images"]) <= 110


@pytest.mark.parametrize(("native", "expected"), [(True, "bf16"), (False, "fp32")])
def test_auto_precision_is_bf16_only_where_the_hardware_runs_it(
    native: bool, expected: str, toy_shard: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Emulated bf16 is ~10x slower than fp32 (an AVX2-only CPU): auto picks fp32 there, and the checkpoint
    records what the run trained in, never "auto"."""
    from demotape.trainer import checkpoint
    from demotape.trainer import train as train_module

    monkeypatch.setattr(sys.modules["demotape.trainer.train"], "native_bf16", lambda device: native)
    said: list[str] = []
    train_module(_config(toy_shard, tmp_path / "run", epochs=1, precision="auto"), say=said.append)
    assert checkpoint.load(tmp_path / "run" / "last.pt")["train"]["precision"] == expected
    assert not any("emulated" in line for line in said)
    if not native:
        said.clear()
        train_module(_config(toy_shard, tmp_path / "bf16", epochs=1, precision="bf16"), say=said.append)
        assert any("emulated" in line and "--precision auto" in line for line in said)
