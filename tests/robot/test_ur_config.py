"""The robot TOML: the shipped example parses; every mistake is one line naming the file and the key."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import pytest

from demotape.robot import RobotError, SimRobot, load_ur_config, open_robot

EXAMPLE = Path(str(resources.files("demotape.robot.hardware").joinpath("ur5e_example.toml")))


def test_the_shipped_example_parses_to_its_documented_values() -> None:
    config = load_ur_config(EXAMPLE)
    assert config.host == "192.168.1.102" and config.model == "ur5e"
    assert config.tcp_pose == (0.0, 0.0, 0.031, 0.0, 0.0, 0.0)
    assert config.payload_mass_kg == 0.25 and config.payload_cog == (0.0, 0.0, 0.02)
    assert config.camera.source == "/dev/video0" and (config.camera.width, config.camera.fps) == (640, 30.0)
    assert config.workspace == EXAMPLE.parent / "lab_workspace.toml"
    assert load_ur_config(EXAMPLE, camera_source="clip.avi").camera.source == "clip.avi"
    assert config.cameras == () and not config.wrench.enabled  # the optional tables are commented out


def test_the_examples_optional_tables_parse_once_uncommented(tmp_path: Path) -> None:
    # Every `# [table]` and `# key = value` line of the example, uncommented, as a lab would.
    lines = [
        line[2:] if re.match(r"^# (\[[a-z.]+\]$|[a-z_]+ = )", line) else line
        for line in EXAMPLE.read_text().splitlines()
    ]
    path = tmp_path / "lab.toml"
    path.write_text("\n".join(lines) + "\n")
    config = load_ur_config(path)
    assert config.wrench.enabled and config.wrench.rate_hz == 125.0 and config.wrench.reference == "tcp"
    (scene,) = config.cameras
    assert (scene.name, scene.mount, scene.camera.source, scene.camera.fps) == ("scene", "world", "/dev/video2", 15.0)
    assert scene.spec().fovy_deg == 55.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[camera]\nsource = 'x.avi'\n", "robot.host is missing"),
        ("[robot]\nhost = 'h'\nspeed = 1\n[camera]\nsource = 'x'\n", r"unknown key\(s\) \['robot.speed'\]"),
        ("[robot]\nhost = 'h'\nmax_linear_speed = 'fast'\n[camera]\nsource = 'x'\n", "robot.max_linear_speed"),
        ("[robot]\nhost = 'h'\nmax_linear_speed = 2.5\n[camera]\nsource = 'x'\n", "max_linear_speed must be <= 1"),
        ("[robot]\nhost = 'h'\n[tcp]\npose = [0, 0, 0.03]\n[camera]\nsource = 'x'\n", "tcp.pose must be a list of 6"),
        ("[robot]\nhost = 'h'\n[camera]\nsource = 'x'\nwidth = 4\n", "camera.width"),
        ("[robot]\nhost = 'h'\n", "camera.source is missing"),
        ("[robots]\nhost = 'h'\n", r"unknown table\(s\) \['robots'\]"),
        ("[robot\nhost = 'h'\n", "is not valid TOML"),
        (
            "[robot]\nhost = 'h'\n[camera]\nsource = 'x'\n[wrench]\nrate_hz = 100\n",
            r"wrench.rate_hz must be one of \[125, 250, 500\]",
        ),
        ("[robot]\nhost = 'h'\n[camera]\nsource = 'x'\n[wrench]\nreference = 'base'\n", "wrench.reference"),
        ("[robot]\nhost = 'h'\n[camera]\nsource = 'x'\n[wrench]\nenabled = 'yes'\n", "wrench.enabled"),
        (
            "[robot]\nhost = 'h'\n[camera]\nsource = 'x'\n[wrench]\nfilter = 1\n",
            r"unknown key\(s\) \['wrench.filter'\]",
        ),
        ("[robot]\nhost = 'h'\n[camera]\nsource = 'x'\n[cameras]\nscene = 1\n", r"\[cameras.NAME\]"),
    ],
)
def test_a_bad_robot_toml_is_one_line_naming_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "lab.toml"
    path.write_text(text)
    with pytest.raises(RobotError, match=message) as err:
        load_ur_config(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_open_robot_builds_the_sim_by_default_and_refuses_what_does_not_fit(tmp_path: Path) -> None:
    robot = open_robot()
    assert isinstance(robot, SimRobot)
    robot.close()
    with pytest.raises(RobotError, match="needs --robot-config"):
        open_robot("ur")
    with pytest.raises(RobotError, match="for --robot ur"):
        open_robot("sim", camera="/dev/video0")
    with pytest.raises(RobotError, match="available: sim, ur"):
        open_robot("kuka")
    with pytest.raises(RobotError, match="robot config not found"):
        open_robot("ur", tmp_path / "none.toml")


def test_a_real_arm_never_falls_back_to_the_sims_workspace(tmp_path: Path) -> None:
    from demotape.robot import workspace_path

    assert workspace_path("sim") is None  # the cup scene's default
    assert workspace_path("sim", override="cell.toml") == Path("cell.toml")
    assert workspace_path("ur", EXAMPLE) == EXAMPLE.parent / "lab_workspace.toml"
    assert workspace_path("ur", EXAMPLE, override="mine.toml") == Path("mine.toml")
    bare = tmp_path / "bare.toml"
    bare.write_text("[robot]\nhost = 'h'\n")
    with pytest.raises(RobotError, match="needs its cell's safety workspace"):
        workspace_path("ur", bare, camera="/dev/video0")
