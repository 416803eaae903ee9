"""A deploy trial through UrRobot + OpenCVCamera on the fake controller, with a tiny random-init policy:
the trial's session passes the deploy-session checks and the report says success is not judged."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch
from rosbags.rosbag2 import Reader as BagReader

from demotape.lab import DeployConfig, LabError, deploy
from demotape.recorder import topics
from demotape.recorder.info import inspect_mcap
from demotape.recorder.ros2 import deserialize
from demotape.robot import OpenCVCamera, RtdeLink, UrRobot
from demotape.trainer import checkpoint
from demotape.trainer.model import ModelConfig, TwistNet
from tests.robot.conftest import ur_config, write_video
from tests.robot.fake_rtde import FakeController

WORKSPACE = Path(__file__).parents[2] / "robot" / "default_workspace.toml"


def save_tiny_policy(path: Path) -> Path:
    """A random-init 64 px TwistNet saved as a checkpoint (no training: only the loop is under test)."""
    torch.manual_seed(0)
    config = ModelConfig(image_size=64, base_width=8, hidden=16, reduce_channels=4)
    checkpoint.save(
        path,
        {"model": asdict(config), "state_dict": TwistNet(config).state_dict(), "twist_mean": [0.0] * 6,
         "twist_std": [0.02, 0.02, 0.02, 0.1, 0.1, 0.1], "epoch": 0, "shard": None},
    )  # fmt: skip
    return path


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_tiny_policy(tmp_path_factory.mktemp("tiny-policy") / "model.pt")


@pytest.fixture
def ur_robot(tmp_path: Path) -> Callable[..., tuple[UrRobot, FakeController]]:
    def _open(frames: int = 300) -> tuple[UrRobot, FakeController]:
        fake = FakeController()
        config = ur_config(write_video(tmp_path / "cam.avi", frames))
        return UrRobot(config, OpenCVCamera(config.camera), link=RtdeLink(*fake.interfaces())), fake

    return _open


def test_a_deploy_trial_runs_through_urrobot(
    tiny_policy: Path, ur_robot: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur_robot()
    config = DeployConfig(
        tiny_policy, tmp_path / "trials", timeout_s=1.0, workspace=WORKSPACE, robot="ur", runtime="torch"
    )
    with robot:
        report = deploy(config, robot=robot)
    (trial,) = report["trials"]
    assert report["success_judged"] is False and trial["success"] is None and "not judged" in report["note"]
    assert trial["ended"] == "timeout" and trial["steps"] == 30 and trial["events"] == []
    assert json.loads((tmp_path / "trials" / "report.json").read_text()) == json.loads(json.dumps(report))
    path = Path(trial["path"])
    counts: Counter[str] = Counter()
    policy_twists = []
    with BagReader(path) as bag:
        assert {c.topic: c.msgtype for c in bag.connections} == {t.name: t.msgtype for t in topics.DEPLOY_TOPICS}
        for conn, _, raw in bag.messages():
            msg = deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
            if conn.topic == topics.POLICY_TWIST.name:
                policy_twists.append(msg.twist.linear.x)
    for topic in (topics.POLICY_TWIST, topics.ROBOT_TWIST, topics.EE_POSE, topics.JOINT_STATES):
        assert counts[topic.name] == 30
    assert np.any(np.array(policy_twists) != 0)  # the network drove the arm
    assert len(fake.speedl_sent()) == 30 and fake.names()[-4:][:2] == ["speedStop", "stopScript"]
    info = inspect_mcap(path)
    meta = info["metadata"]["demotape.session"]
    assert info["complete"] and meta["kind"] == "deploy" and meta["robot"] == "ur:ur5e"
    assert json.loads(info["metadata"]["demotape.summary"]["outcome"])["success"] is None


def test_a_fault_during_a_trial_is_in_the_report_and_the_session(
    tiny_policy: Path, ur_robot: Callable[..., tuple[UrRobot, FakeController]], tmp_path: Path
) -> None:
    robot, fake = ur_robot()
    config = DeployConfig(
        tiny_policy, tmp_path / "trials", timeout_s=0.6, workspace=WORKSPACE, robot="ur", runtime="torch"
    )
    fake.inject("protective_stop")
    with robot:
        report = deploy(config, robot=robot)
    (trial,) = report["trials"]
    assert [e["kind"] for e in trial["events"]] == ["protective_stop"]
    assert fake.speedl_sent() == []  # the stopped arm was never commanded


def test_a_real_arm_without_its_workspace_is_refused(tiny_policy: Path, tmp_path: Path) -> None:
    lab = tmp_path / "lab.toml"
    lab.write_text("[robot]\nhost = '10.0.0.2'\n[camera]\nsource = '/dev/video0'\n")
    config = DeployConfig(tiny_policy, tmp_path / "trials", robot="ur", robot_config=lab)
    with pytest.raises(LabError, match="needs its cell's safety workspace"):
        deploy(config)
