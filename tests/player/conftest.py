"""The player's fixtures beyond the shared ones: sessions with the sensors beyond the wrist camera, recorded
through the real loop and writer on `tests/_sensors.py`'s `SensorSim` (real renders, a synthetic wrench and
gripper whose values are known)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests._sensors import record_sensor_session
from tests.player._rig import GRIPPER, HAND_CAMERA, record_rig_session


@pytest.fixture(scope="session")
def sensor_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20-second cup session (its first demo starts after the teacher's 5-20 s of repositioning) with the
    world-fixed `scene` camera, a 125 Hz synthetic wrench and a gripper."""
    return record_sensor_session(tmp_path_factory.mktemp("sensors"), seconds=20.0, camera_size=64)


@pytest.fixture(scope="session")
def rig_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3-second session with a flange-mounted camera (`hand`) and a gripper tool, on top of the sensors."""
    return record_rig_session(tmp_path_factory.mktemp("rig"), (HAND_CAMERA,), GRIPPER)
