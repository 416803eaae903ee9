"""`demotape check` on the sensors beyond the wrist camera, in a real session rewritten by a writer that is not
demotape (the mcap library's Writer, rosbags' CDR: tests/dataset/_foreign.py), one fault each."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from demotape.dataset.check import check

from ._foreign import SCENE_IMAGE, WRENCH, Alter, Message, between, rewrite, sensor_session, with_stamp

# A still sensor's reading: a bias and noise (tests/_sensors.py's wrench_at swings by newtons, as a sensor at rest
# does not; every case below starts from this).
BIAS = (0.4, -0.3, -4.0, 0.02, -0.01, 0.005)


def _set(m: Message, values: tuple[float, ...]) -> Message:
    f, t = m.msg.wrench.force, m.msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = values
    return m


def steady(m: Message, first: int) -> list[Message]:
    if m.topic == WRENCH:
        rng = np.random.default_rng(m.stamp)
        noise = rng.normal(0.0, 1.0, 6) * np.array([0.05] * 3 + [0.003] * 3)
        return [_set(m, tuple(float(b + n) for b, n in zip(BIAS, noise, strict=True)))]
    return [m]


def on_steady(fault: Alter) -> Alter:
    return lambda m, first: [out for s in steady(m, first) for out in fault(s, first)]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return sensor_session(tmp_path_factory.getbasetemp())


def findings(recorded: Path, tmp_path: Path, fault: Alter, meta=None) -> list:  # type: ignore[no-untyped-def]
    path = rewrite(recorded, tmp_path / "foreign.mcap", on_steady(fault), meta)
    (report,) = check([path]).inputs
    return report.findings


def test_a_clean_sensor_session_is_clean(recorded: Path, tmp_path: Path) -> None:
    assert findings(recorded, tmp_path, lambda m, first: [m]) == []


def test_a_frozen_second_camera_is_flagged(recorded: Path, tmp_path: Path) -> None:
    held: list[bytes] = []

    def freeze(m: Message, first: int) -> list[Message]:
        if m.topic == SCENE_IMAGE and between(m, first, 15.0, 18.0):
            held[:] = held or [bytes(m.msg.data)]
            m.msg.data = np.frombuffer(held[0], np.uint8)
        return [m]

    (f,) = findings(recorded, tmp_path, freeze)
    assert f.check == "frozen" and SCENE_IMAGE in f.detail
    assert 2.5 < f.end_s - f.start_s < 3.1 and "unchanged" in f.detail and "while the arm moved" in f.detail


def test_a_second_camera_dropping_to_10_hz_is_flagged(recorded: Path, tmp_path: Path) -> None:
    count = iter(range(10**6))

    def ten_hz(m: Message, first: int) -> list[Message]:  # keep 2 of every 3 frames of 15 Hz in [5, 12) s
        if m.topic == SCENE_IMAGE and between(m, first, 5.0, 12.0) and next(count) % 3 == 2:
            return []
        return [m]

    (f,) = findings(recorded, tmp_path, ten_hz)
    assert f.check == "rate_sag" and SCENE_IMAGE in f.detail
    assert "at 10.0 Hz, below 80% of 15.0 Hz" in f.detail and 4.0 < f.start_s < 6.5 and 10.5 < f.end_s < 12.5


def test_a_second_camera_lagging_the_wrist_is_flagged(recorded: Path, tmp_path: Path) -> None:
    def late(m: Message, first: int) -> list[Message]:  # captured 150 ms before it was logged, from 5 s on
        if m.topic == SCENE_IMAGE and between(m, first, 5.0, 60.0):
            return [m._replace(msg=with_stamp(m.msg, m.stamp - 150_000_000))]
        return [m]

    (f,) = findings(recorded, tmp_path, late)
    assert f.check == "camera_skew" and SCENE_IMAGE in f.detail and "by up to 150 ms (more than 50 ms)" in f.detail
    assert 4.8 < f.start_s < 5.0 and f.end_s > 19.0


def test_a_second_camera_that_never_sends_a_frame_is_flagged(recorded: Path, tmp_path: Path) -> None:
    (f,) = findings(recorded, tmp_path, lambda m, first: [] if m.topic == SCENE_IMAGE else [m])
    assert f.check == "camera_silent" and SCENE_IMAGE in f.detail
    assert "never sends a frame (listed at 15 Hz)" in f.detail


def test_a_wrench_stale_for_a_second_is_flagged(recorded: Path, tmp_path: Path) -> None:
    def stale(m: Message, first: int) -> list[Message]:
        return [] if m.topic == WRENCH and between(m, first, 6.0, 7.0) else [m]

    (f,) = findings(recorded, tmp_path, stale)
    assert f.check == "wrench_stale" and WRENCH in f.detail and "no sample for 1.01 s" in f.detail
    assert f.start_s == pytest.approx(5.992, abs=0.01)


def test_a_saturated_wrench_is_flagged_at_the_sensors_range(recorded: Path, tmp_path: Path) -> None:
    def pressed(m: Message, first: int) -> list[Message]:
        if m.topic == WRENCH and between(m, first, 16.0, 16.5):
            # fz at the range, tx large but inside its own (a push's impact, as push.toml records them): fz named
            return [_set(m, (*BIAS[:2], -50.0, -6.0, *BIAS[4:]))]
        return [m]

    (f,) = findings(recorded, tmp_path, pressed)
    assert f.check == "wrench_saturated" and WRENCH in f.detail
    assert "63 samples saturated, at the sensor's range (50 N, 10 N m): fz -50.00 N" in f.detail
    assert f.demo == 0


def test_a_wrench_held_at_a_large_value_is_saturated_where_the_range_is_unknown(recorded: Path, tmp_path: Path) -> None:
    def clipped(m: Message, first: int) -> list[Message]:
        if m.topic == WRENCH and between(m, first, 16.0, 16.5):
            return [_set(m, (*BIAS[:2], -31.5, *BIAS[3:]))]
        return [m]

    def no_range(meta: dict[str, str]) -> dict[str, str]:
        return {**meta, "wrench": '{"topic": "/wrench", "frame_id": "tool0", "rate_hz": 125.0}'}

    (f,) = findings(recorded, tmp_path, clipped, no_range)
    assert f.check == "wrench_saturated" and "held at one large value" in f.detail and "fz -31.50 N" in f.detail


def test_a_nan_wrench_is_flagged(recorded: Path, tmp_path: Path) -> None:
    def nan(m: Message, first: int) -> list[Message]:
        if m.topic == WRENCH and between(m, first, 10.0, 10.02):
            return [_set(m, (math.nan, *BIAS[1:]))]
        return [m]

    (f,) = findings(recorded, tmp_path, nan)
    assert f.check == "wrench_nonfinite" and "3 NaN or infinite samples" in f.detail and WRENCH in f.detail


def test_a_wrench_drifting_at_rest_is_flagged(recorded: Path, tmp_path: Path) -> None:
    def drift(m: Message, first: int) -> list[Message]:  # fz grows by 0.5 N a second
        if m.topic == WRENCH:
            f = m.msg.wrench.force
            f.z += 0.5 * (m.stamp - first) / 1e9
        return [m]

    (f,) = findings(recorded, tmp_path, drift)
    assert f.check == "wrench_drift" and WRENCH in f.detail and "at rest the mean wrench moved" in f.detail
    moved = float(f.detail.split("moved ")[1].split(" N")[0])
    assert 4.0 < moved < 6.0
