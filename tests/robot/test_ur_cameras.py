"""Several OpenCV cameras on the UR backend, video files standing in for /dev/video devices: `--camera
wrist=...,scene=...` and the robot TOML's `[cameras.NAME]`, each camera at its own rate with its own capture
stamps, recorded on /camera/NAME/* beside the wrist camera's topic; a camera that does not open is one line
naming it and no file."""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from demotape.cli import main
from demotape.recorder import LoopConfig
from demotape.recorder import topics as T
from demotape.recorder.info import inspect_mcap
from demotape.recorder.plan import SessionPlan
from demotape.robot import RobotError, UrRobot, load_workspace, open_robot
from demotape.robot.hardware.cameras import parse_camera_sources
from demotape.robot.hardware.ur_config import load_ur_config

from .conftest import H, W
from .fake_rtde import FakeController
from .test_camera import avi_frames
from .test_ur import PatternSource, messages

SW, SH, SCENE_FPS = 80, 60, 15.0


def scene_video(path: Path, frames: int = 120) -> Path:
    """A 15 fps MJPG video of its own size, each frame different."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), SCENE_FPS, (SW, SH))
    for i in range(frames):
        img = np.full((SH, SW, 3), (10 + 3 * i) % 256, np.uint8)
        cv2.circle(img, (i % SW, SH // 2), 6, (0, 255, 0), -1)
        writer.write(img)
    writer.release()
    return path


def lab_toml(tmp_path: Path, wrist: Path, scene_table: str | None = None) -> Path:
    """A robot TOML with the wrist camera and a `scene` camera fixed in the cell."""
    (tmp_path / "ws.toml").write_text("[[sphere]]\ncenter = [0.0, 0.0, 0.0]\nradius = 3.0\n")
    table = scene_table if scene_table is not None else (
        f'source = "{tmp_path / "unused.avi"}"\nwidth = {SW}\nheight = {SH}\nfps = {SCENE_FPS}\nfovy_deg = 50.0\n'
        "position = [1.2, 0.0, 0.8]\nlook_at = [0.45, 0.0, 0.05]\n"
    )  # fmt: skip
    path = tmp_path / "lab.toml"
    path.write_text(
        f'[robot]\nhost = "fake-ur"\nworkspace = "ws.toml"\nwatchdog_hz = 0.5\n[tcp]\npose = [0, 0, 0.031, 0, 0, 0]\n'
        f'[camera]\nsource = "{wrist}"\nwidth = {W}\nheight = {H}\n[cameras.scene]\n{table}'
    )
    return path


@pytest.fixture
def sources(video: Callable[..., Path], tmp_path: Path) -> tuple[Path, Path, str]:
    """(robot TOML, scene video, the --camera value naming both cameras)."""
    scene = scene_video(tmp_path / "scene.avi")
    wrist = video(300)
    return lab_toml(tmp_path, wrist), scene, f"wrist={wrist},scene={scene}"


def test_camera_option_names_each_camera_and_a_bare_source_is_the_wrist() -> None:
    assert parse_camera_sources("/dev/video0") == {"wrist": "/dev/video0"}
    assert parse_camera_sources("wrist=/dev/video0,scene=/dev/video2") == {
        "wrist": "/dev/video0",
        "scene": "/dev/video2",
    }
    for bad, why in (("wrist=a,wrist=b", "twice"), ("scene=", "NAME=SOURCE"), ("Scene=a", "lowercase")):
        with pytest.raises(RobotError, match=why):
            parse_camera_sources(bad)


def test_the_toml_describes_each_camera_and_the_cli_gives_its_device(sources: tuple[Path, Path, str]) -> None:
    toml, scene, option = sources
    config = load_ur_config(toml, option)
    (cam,) = config.cameras
    assert cam.camera.source == str(scene) and cam.mount == "world" and cam.camera.fps == SCENE_FPS
    spec = cam.spec()
    assert (spec.name, spec.width, spec.height, spec.fovy_deg, spec.rate_hz) == ("scene", SW, SH, 50.0, SCENE_FPS)
    assert load_ur_config(toml, str(scene)).camera.source == str(scene)  # a bare --camera: the wrist camera


@pytest.mark.parametrize(
    ("table", "option", "why"),
    [
        ("position = [1, 0, 1]\nlook_at = [0, 0, 0]\nsource = 'x'\n", None, r"cameras\.scene\.fovy_deg is missing"),
        ("fovy_deg = 50\nlook_at = [0, 0, 0]\nsource = 'x'\n", None, r"cameras\.scene\.position is missing"),
        (
            "fovy_deg = 50\nposition = [1, 0, 1]\nlook_at = [0, 0, 0]\nsource = 'x'\nzoom = 2\n",
            None,
            r"cameras\.scene\.zoom",
        ),
        ("fovy_deg = 50\nposition = [1, 0, 1]\nlook_at = [0, 0, 0]\nsource = 'x'\nfps = 60\n", None, "above the wrist"),
        ("fovy_deg = 50\nposition = [1, 0, 1]\nlook_at = [0, 0, 0]\nsource = 'x'\nmount = 'ceiling'\n", None, "mount"),
        ("fovy_deg = 50\nposition = [1, 0, 1]\nlook_at = [0, 0, 0]\nsource = 'x'\n", "top=/dev/video4", "'top'"),
    ],
)
def test_a_bad_camera_table_is_one_line_naming_the_key(
    tmp_path: Path, video: Callable[..., Path], table: str, option: str | None, why: str
) -> None:
    with pytest.raises(RobotError, match=why) as err:
        load_ur_config(lab_toml(tmp_path, video(300), table), option)
    assert "lab.toml" in str(err.value) and "\n" not in str(err.value)


def test_each_camera_is_recorded_at_its_own_rate_with_its_own_stamps(
    sources: tuple[Path, Path, str], tmp_path: Path
) -> None:
    toml, scene, option = sources
    fake = FakeController()
    robot = open_robot("ur", toml, option, link=fake_link(fake))
    assert isinstance(robot, UrRobot)
    with robot:
        (spec,) = robot.cameras
        assert (spec.name, spec.mount, spec.width, spec.height, spec.rate_hz) == ("scene", "world", SW, SH, 15.0)
        workspace = load_workspace(tmp_path / "ws.toml")
        done = (
            SessionPlan.new(tmp_path / "rec", "teleop")
            .for_robot(robot, workspace)
            .run(robot, PatternSource(), workspace, LoopConfig(60))
        )
    msgs = messages(done.path)
    images = msgs[T.camera_image("scene").name]
    infos = msgs[T.camera_info("scene").name]
    stamps = [t for t, _ in images]
    # Each of the scene camera's frames once, stamped when it arrived (not on the wrist camera's ticks), with
    # its intrinsics at the same stamp; about half as many as the wrist camera's at 15 of 30 Hz.
    assert stamps == sorted(set(stamps)) and [t for t, _ in infos] == stamps
    assert all(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t for t, m in images)
    assert all(m.header.frame_id == "scene_optical" for _, m in images)
    assert not set(stamps) & {t for t, _ in msgs[T.IMAGE.name]}
    assert 0.3 * len(msgs[T.IMAGE.name]) <= len(images) <= 0.7 * len(msgs[T.IMAGE.name])
    chunks = avi_frames(scene)
    where = [chunks.index(bytes(m.data)) for _, m in images]  # the camera's own JPEG, byte for byte, in order
    assert where == sorted(set(where))
    info = infos[0][1]
    assert (info.width, info.height) == (SW, SH) and info.k[0] == pytest.approx(SH / 2 / np.tan(np.radians(25)))
    meta = inspect_mcap(done.path)
    (declared,) = json.loads(meta["metadata"]["demotape.session"]["cameras"])
    assert (
        declared["name"] == "scene"
        and declared["rate_hz"] == 15.0
        and declared["topic"] == T.camera_image("scene").name
    )
    cams = meta["sensors"]["cameras"]
    assert (
        cams["scene"]["rate_hz"] == pytest.approx(15.0, rel=0.25)
        and cams["wrist"]["rate_hz"] > cams["scene"]["rate_hz"]
    )
    backend = json.loads(meta["metadata"]["demotape.session"]["robot_backend"])
    assert backend["cameras"]["scene"]["fourcc"] == "MJPG" and backend["cameras"]["scene"]["mount"] == "world"


def fake_link(fake: FakeController) -> Any:
    from demotape.robot import RtdeLink

    return RtdeLink(*fake.interfaces())


def test_a_camera_that_does_not_open_is_one_line_naming_it_and_writes_nothing(
    sources: tuple[Path, Path, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    toml, _, option = sources
    missing = option.split(",")[0] + ",scene=/dev/video97"
    before = {t.ident for t in threading.enumerate()}
    with pytest.raises(RobotError, match=r"camera 'scene': cannot open camera /dev/video97"):
        open_robot("ur", toml, missing, link=fake_link(FakeController()))
    # The wrist camera, opened first, was released again: no reader thread is left behind.
    assert not [t for t in threading.enumerate() if t.ident not in before and t.name == "demotape-camera"]
    monkeypatch.setattr("demotape.robot.hardware.ur.connect_rtde", lambda host: fake_link(FakeController()))
    out = tmp_path / "rec"
    code = main(["teleop", "--robot", "ur", "--robot-config", str(toml), "--camera", missing, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "'scene'" in err[0] and "/dev/video97" in err[0]
    assert not out.exists() or not any(out.iterdir())
