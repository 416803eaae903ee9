"""`--robot ur` on the command line: the arguments, and one-line errors where no arm answers."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.cli import main
from demotape.cli.robot import ROBOT_FLAGS
from demotape.robot import BACKENDS
from tests.lab.test_deploy_ur import save_tiny_policy
from tests.robot.conftest import write_video


def test_the_cli_offers_every_backend() -> None:
    assert tuple(ROBOT_FLAGS[0].choices or ()) == BACKENDS


def test_record_says_it_is_sim_only(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["record", "--help"])
    assert "Sim only" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ([], "cannot connect to the UR controller at 127.0.0.1"),
        (["--poses", "default"], "--poses, --trials POSESxN and --workers are for the sim"),
    ],
)
def test_deploy_on_an_arm_that_is_not_there_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], needle: str
) -> None:
    lab = tmp_path / "lab.toml"
    ws = Path(__file__).parents[1] / "robot" / "default_workspace.toml"
    lab.write_text(f"[robot]\nhost = '127.0.0.1'\nworkspace = '{ws}'\n[camera]\nwidth = 64\nheight = 48\n")
    video = write_video(tmp_path / "cam.avi", 30)
    policy = save_tiny_policy(tmp_path / "model.pt")
    args = ["deploy", str(policy), "--out", str(tmp_path / "t"), "--robot", "ur", "--robot-config", str(lab)]
    assert main([*args, "--camera", str(video), "--quiet", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_teleop_on_an_arm_without_its_workspace_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lab = tmp_path / "lab.toml"
    lab.write_text("[robot]\nhost = '127.0.0.1'\n[camera]\nsource = '/dev/video0'\n")
    assert main(["teleop", "--out", str(tmp_path), "--robot", "ur", "--robot-config", str(lab)]) == 2
    err = capsys.readouterr().err.strip()
    assert "needs its cell's safety workspace" in err and len(err.splitlines()) == 1


def test_teleop_on_an_arm_that_is_not_there_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lab = tmp_path / "lab.toml"
    ws = Path(__file__).parents[1] / "robot" / "default_workspace.toml"
    lab.write_text(f"[robot]\nhost = '127.0.0.1'\nworkspace = '{ws}'\n[camera]\nwidth = 64\nheight = 48\n")
    video = write_video(tmp_path / "cam.avi", 30)
    args = ["teleop", "--out", str(tmp_path), "--robot", "ur", "--robot-config", str(lab), "--camera", str(video)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot connect to the UR controller at 127.0.0.1" in err and len(err.splitlines()) == 1
