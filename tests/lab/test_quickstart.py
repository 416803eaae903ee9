"""`quickstart` at tiny size: every stage runs and every artifact it lists exists."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.lab import LabError, QuickstartConfig, quickstart


def test_quickstart_makes_every_artifact(tmp_path: Path) -> None:
    lines: list[str] = []
    config = QuickstartConfig(tmp_path / "qs", minutes=0.5, image_size=64, epochs=1, timeout_s=1.0)
    artifacts = quickstart(config, say=lines.append)
    assert [a.what for a in artifacts] == [
        "teleop session (MCAP)",
        "training shard",
        "policy",
        "deployment report",
        "replay report",
        "session + policy view",
    ]
    assert all(a.path.exists() for a in artifacts)
    assert [line[:3] for line in lines if line[:1].isdigit()] == ["1/6", "2/6", "3/6", "4/6", "5/6", "6/6"]
    with pytest.raises(LabError, match="--force"):
        quickstart(config, say=lines.append)
