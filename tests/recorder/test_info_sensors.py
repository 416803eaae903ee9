"""`info` of a session with sensors beyond the wrist camera (tests/_sensors.py: a `scene` camera at 15 Hz, the
wrench at 125 Hz, a gripper): each camera's frames and rate beside the rate the metadata declares, the wrench's
samples and rate, the gripper's messages; in text and in --json. A session without them shows no sensors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demotape.cli import main
from demotape.recorder import RecordResult
from demotape.recorder.info import inspect_mcap
from tests._sensors import SCENE_CAMERA, WRENCH_HZ, record_sensor_session

SECONDS = 3.0


@pytest.fixture(scope="module")
def sensor_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_sensor_session(tmp_path_factory.mktemp("sensors"), seconds=SECONDS, camera_size=32)


def test_info_counts_each_sensor_at_its_rate(sensor_session: Path) -> None:
    info = inspect_mcap(sensor_session)
    sensors, topics = info["sensors"], info["topics"]
    ticks = topics["/robot/twist"]["count"]
    assert ticks == round(SECONDS * 30)
    scene, wrist = sensors["cameras"]["scene"], sensors["cameras"]["wrist"]
    assert scene["topic"] == "/camera/scene/image/compressed" and scene["declared_hz"] == SCENE_CAMERA.rate_hz
    # The sim takes the scene camera's frame at every other 30 Hz tick: exactly 15 Hz on the session clock.
    assert scene["frames"] == ticks // 2 and scene["rate_hz"] == pytest.approx(15.0, rel=1e-6)
    assert scene["camera_info"] == scene["frames"] and scene["max_gap_s"] == pytest.approx(1 / 15, abs=1e-6)
    assert wrist["topic"] == "/camera/image/compressed" and wrist["rate_hz"] == pytest.approx(30.0, rel=1e-6)
    assert wrist["declared_hz"] == 30.0 and "camera_info" not in wrist
    wrench = sensors["wrench"]
    # 125 samples a second, each at its own stamp: those up to the last tick's stamp, from t = 0.
    last_tick_s = (ticks - 1) / 30
    assert wrench["samples"] == int(last_tick_s * WRENCH_HZ + 1e-9) + 1
    assert wrench["rate_hz"] == pytest.approx(WRENCH_HZ, rel=1e-6) and wrench["declared_hz"] == WRENCH_HZ
    assert wrench["max_gap_s"] == pytest.approx(1 / WRENCH_HZ, abs=1e-6)
    grip = sensors["gripper"]
    assert grip["command"]["count"] == grip["state"]["count"] == ticks
    assert grip["state"]["topic"] == "/gripper/state" and grip["state"]["rate_hz"] == pytest.approx(30.0, rel=1e-6)


def test_info_prints_the_sensors_table_and_json(sensor_session: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(sensor_session), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["sensors"] == inspect_mcap(sensor_session)["sensors"]
    assert main(["info", str(sensor_session)]) == 0
    text = capsys.readouterr().out
    rows = {line.split("│")[1].strip(): line for line in text.splitlines() if line.count("│") >= 6}
    assert "15.00" in rows["camera scene"] and "/camera/scene/image/compressed" in rows["camera scene"]
    assert "125.00" in rows["wrench"] and "125" in rows["wrench"].split("│")[5]
    assert {"camera wrist", "gripper command", "gripper state"} <= set(rows)


def test_a_session_without_sensors_shows_none(session: RecordResult, capsys: pytest.CaptureFixture[str]) -> None:
    assert "sensors" not in inspect_mcap(session.path)
    assert main(["info", str(session.path)]) == 0
    assert "sensors" not in capsys.readouterr().out
