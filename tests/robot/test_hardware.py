"""Checks on a lab's real arm and camera (docs/hardware.md, "Hardware tests"). Skipped unless the hardware is
there: DEMOTAPE_UR_HOST names the controller (remote control on, the arm clear to move a few millimetres),
DEMOTAPE_UR_CONFIG the robot TOML, and a /dev/video* device (or DEMOTAPE_CAMERA) the camera.

    DEMOTAPE_UR_HOST=192.168.1.102 DEMOTAPE_UR_CONFIG=lab.toml .venv/bin/python -m pytest -m hardware -v
"""

from __future__ import annotations

import glob
import os
import time

import numpy as np
import pytest

from demotape.robot import CameraConfig, OpenCVCamera, Twist, UrRobot, load_ur_config
from demotape.robot.geometry import matrix_from_quat_xyzw

pytestmark = pytest.mark.hardware

HOST = os.environ.get("DEMOTAPE_UR_HOST")
CAMERA = os.environ.get("DEMOTAPE_CAMERA") or next(iter(sorted(glob.glob("/dev/video*"))), None)
needs_arm = pytest.mark.skipif(
    not (HOST and os.environ.get("DEMOTAPE_UR_CONFIG") and CAMERA),
    reason="no UR arm: set DEMOTAPE_UR_HOST, DEMOTAPE_UR_CONFIG (and a camera) to run",
)
needs_camera = pytest.mark.skipif(CAMERA is None, reason="no camera: no /dev/video* and no DEMOTAPE_CAMERA")


@needs_camera
def test_the_camera_gives_30_fps_at_the_configured_size() -> None:
    assert CAMERA is not None
    config = CameraConfig(CAMERA, width=int(os.environ.get("DEMOTAPE_CAMERA_WIDTH", 640)),
                          height=int(os.environ.get("DEMOTAPE_CAMERA_HEIGHT", 480)))  # fmt: skip
    with OpenCVCamera(config) as camera:
        frames, seq = [], -1
        while len(frames) < 60:
            frame = camera.read(1.0, after_seq=seq)
            assert frame is not None and frame.seq > seq
            frames.append(frame)
            seq = frame.seq
        print(camera.settings())
    rate = (len(frames) - 1) / ((frames[-1].stamp_ns - frames[0].stamp_ns) / 1e9)
    assert abs(rate - config.fps) < 2.0
    assert frames[0].image.shape == (config.height, config.width, 3)


@needs_arm
def test_a_small_twist_moves_the_camera_along_its_own_x_and_close_stops() -> None:
    config = load_ur_config(os.environ["DEMOTAPE_UR_CONFIG"], camera_source=CAMERA)
    assert config.host == HOST
    with UrRobot(config, OpenCVCamera(config.camera)) as robot:
        start = robot.observe()
        for _ in range(15):  # 0.5 s at 1 cm/s: 5 mm along image-right
            robot.observe()
            assert robot.command(Twist(0.01, 0, 0, 0, 0, 0)) != Twist()
        for _ in range(10):
            robot.observe()
            robot.command(Twist())
        time.sleep(0.3)
        end = robot.observe()
        assert robot.poll_events() == []
    moved = end.ee_pose.position - start.ee_pose.position
    assert 0.002 < float(np.linalg.norm(moved)) < 0.01
    along = matrix_from_quat_xyzw(start.ee_pose.quat_xyzw).T @ moved  # in the camera frame
    assert along[0] > 0.8 * np.linalg.norm(moved), f"moved {along} in the camera frame, not along +x"
