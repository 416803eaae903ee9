"""The examples run as a user would run them (at tiny size)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600)


def test_record_and_read(tmp_path: Path) -> None:
    proc = _run(str(EXAMPLES / "record_and_read.py"), str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "record button pressed" in proc.stdout


def test_pipeline_tiny(tmp_path: Path) -> None:
    proc = _run(str(EXAMPLES / "pipeline.py"), str(tmp_path), "--tiny")
    assert proc.returncode == 0, proc.stderr
    assert "replayed" in proc.stdout and (tmp_path / "replay" / "report.json").exists()


def test_ingest_rosbag(tmp_path: Path) -> None:
    proc = _run(str(EXAMPLES / "ingest_rosbag.py"), str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "bag-1: 60 images from /camera/color/image_raw paired with /servo/cmd_vel" in proc.stdout


@pytest.mark.parametrize("name", ["tight_workspace.toml", "poses.toml"])
def test_config_examples_load(name: str) -> None:
    if name == "poses.toml":
        from demotape.lab import load_poses

        assert [p.name for p in load_poses(EXAMPLES / name)] == ["above-high", "left", "behind-tilted"]
    else:
        from demotape.robot import load_workspace

        assert load_workspace(EXAMPLES / name).tilt is not None
