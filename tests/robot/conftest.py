"""Fixtures for the real-robot backends without hardware: short video files written with cv2.VideoWriter
(played through OpenCVCamera as a camera), and a UrRobot on the fake controller of fake_rtde.py."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from demotape.robot import CameraConfig, OpenCVCamera, RtdeLink, UrConfig, UrRobot

from .fake_rtde import FakeController

W, H, FPS = 64, 48, 30.0


def write_video(path: Path, frames: int, fourcc: str = "MJPG") -> Path:
    """A video of `frames` frames, each different (a moving square and the frame number)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), FPS, (W, H))
    assert writer.isOpened(), f"OpenCV cannot write {fourcc} to {path.suffix}"
    for i in range(frames):
        img = np.full((H, W, 3), (40 + 2 * i) % 256, np.uint8)
        cv2.rectangle(img, (i % (W - 10), 10), (i % (W - 10) + 10, 20), (0, 0, 255), -1)
        cv2.putText(img, str(i), (2, H - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        writer.write(img)
    writer.release()
    return path


@pytest.fixture(scope="session")
def video(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """Factory: video(frames=300, suffix='.avi', fourcc='MJPG') -> a cached video file."""
    cache: dict[tuple[int, str, str], Path] = {}

    def _video(frames: int = 300, suffix: str = ".avi", fourcc: str = "MJPG") -> Path:
        key = (frames, suffix, fourcc)
        if key not in cache:
            cache[key] = write_video(tmp_path_factory.mktemp("video") / f"cam{suffix}", frames, fourcc)
        return cache[key]

    return _video


def ur_config(source: Path, **overrides: object) -> UrConfig:
    # A 0.5 Hz watchdog (the TOML's default is 10 Hz): on two shared cores at load 6, ticks of 100-500 ms
    # happen (benchmarks/ur_loop_speed.py) and would trip it; only the test that stalls the host on purpose
    # arms a fast one.
    values: dict[str, object] = {
        "tcp_pose": (0.0, 0.0, 0.031, 0.0, 0.0, 0.0),
        "max_linear_speed": 0.1,
        "watchdog_hz": 0.5,
    }
    values.update(overrides)
    camera = CameraConfig(str(source), W, H, FPS)
    return UrConfig("fake-ur", camera, **values)  # type: ignore[arg-type]


@pytest.fixture
def ur(video: Callable[..., Path]) -> Iterator[Callable[..., tuple[UrRobot, FakeController]]]:
    """Factory: ur(frames=300, **UrConfig overrides) -> (a UrRobot on a fake controller, the controller)."""
    opened: list[UrRobot] = []

    def _ur(frames: int = 300, suffix: str = ".avi", **overrides: object) -> tuple[UrRobot, FakeController]:
        controller = FakeController()
        config = ur_config(video(frames, suffix), **overrides)
        robot = UrRobot(config, OpenCVCamera(config.camera), link=RtdeLink(*controller.interfaces()))
        opened.append(robot)
        return robot, controller

    yield _ur
    for robot in opened:
        robot.close()
