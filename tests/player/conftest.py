"""A tiny trained policy to view and replay with (64 px, narrow trunk, one epoch on the shared session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.dataset import SliceConfig, slice_sessions
from demotape.recorder import RecordResult
from demotape.trainer import TrainConfig, train


@pytest.fixture(scope="session")
def shard(session: RecordResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("player-shards")
    (summary,) = slice_sessions(SliceConfig((session.path,), out, (1.0,), val_fraction=0.5))
    return summary.path


@pytest.fixture(scope="session")
def policy_path(shard: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("player-run")
    train(
        TrainConfig(
            shard, run, epochs=1, image_size=64, batch_size=16, base_width=8, hidden=32, reduce_channels=8, max_steps=5
        ),
        say=lambda line: None,
    )
    return run / "model.pt"
