"""Shared fixtures: small, real artefacts built in code (a short sim session, tiny MCAP files, a shard of it and
a tiny policy trained on it: 64 px, narrow trunk, a few steps, to view, replay and deploy with)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from demotape.dataset import SliceConfig, slice_sessions
from demotape.recorder import RecordConfig, RecordResult, record_session
from demotape.trainer import TrainConfig, train


@pytest.fixture(scope="session")
def record(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., RecordResult]:
    """Factory: records a short sim session (default 15 s of session clock, 64 px) and returns its result."""

    def _record(minutes: float = 0.25, camera_size: int = 64, **kwargs: object) -> RecordResult:
        out = tmp_path_factory.mktemp("rec")
        return record_session(RecordConfig(out_dir=out, minutes=minutes, camera_size=camera_size, **kwargs))  # type: ignore[arg-type]

    return _record


@pytest.fixture(scope="session")
def session(record: Callable[..., RecordResult]) -> RecordResult:
    """One 40-second, 224-px session shared by the read-back tests."""
    return record(minutes=40 / 60, camera_size=224, seed=1)


@pytest.fixture
def session_path(session: RecordResult) -> Path:
    return session.path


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
