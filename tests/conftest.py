"""Shared fixtures: small, real artefacts built in code (a short sim session, tiny MCAP files)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from demotape.recorder import RecordConfig, RecordResult, record_session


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
