"""The session plan: one assembly of a session file's name, identity, topics, metadata and sim parts for every
kind of session."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from demotape.recorder import RecorderError, SessionPlan, topics
from demotape.robot import SimConfig, SimRobot, Twist, load_task


def test_a_new_plan_makes_its_folder_and_names_its_file_by_kind_start_and_id(tmp_path: Path) -> None:
    plan = SessionPlan.new(tmp_path / "a" / "b", "deploy")
    assert plan.path.parent.is_dir() and plan.topics == topics.DEPLOY_TOPICS
    assert re.fullmatch(r"deploy-\d{8}T\d{6}Z-[0-9a-f]{8}\.mcap", plan.path.name)
    assert plan.path.name.endswith(f"{plan.session_id[:8]}.mcap") and len(plan.session_id) == 32
    assert plan.started.strftime("%Y%m%dT%H%M%SZ") in plan.path.name
    assert SessionPlan.new(tmp_path, "deploy").session_id != plan.session_id


def test_an_unknown_kind_or_an_unmakeable_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match=r"unknown session kind 'record' \(known: teleop, deploy\)"):
        SessionPlan.new(tmp_path, "record")
    (tmp_path / "file").write_text("")
    with pytest.raises(RecorderError, match="cannot create output directory"):
        SessionPlan.new(tmp_path / "file" / "sub", "teleop")


@pytest.mark.parametrize(("task", "varied"), [("cup", False), ("cup-varied", True)])
def test_a_sim_plan_records_the_cup_its_world_and_a_varied_scene(tmp_path: Path, task: str, varied: bool) -> None:
    with SimRobot(SimConfig(16, 16), start_ns=0, task=load_task(task)) as sim:
        plan = SessionPlan.new(tmp_path, "teleop").for_sim(sim, sim.task.workspace(), seed=7)
        assert plan.topics == (*topics.TELEOP_TOPICS, topics.TARGET_POSE, *((topics.SCENE,) if varied else ()))
        assert plan.attachments == (("world.xml", "application/xml", sim.mjcf.encode()),)
        assert plan.target is not None and plan.target() == tuple(float(v) for v in sim.target_position())
        assert (plan.scene is not None) == varied
        meta = plan.with_metadata(extra="1").metadata
    assert meta["session_id"] == plan.session_id and meta["kind"] == "teleop" and meta["seed"] == "7"
    assert list(meta)[-1] == "extra" and "extra" not in plan.metadata  # added last, to a new plan


class _Arm:
    rate_hz = 30.0

    def metadata(self) -> dict[str, Any]:
        return {"robot": "fake:arm", "camera": {"width": 8}}

    def command(self, twist: Twist) -> Twist:
        return twist


def test_a_robot_plan_has_the_backends_keys_and_no_sim_parts(tmp_path: Path) -> None:
    task = load_task()
    plan = SessionPlan.new(tmp_path, "deploy").for_robot(_Arm(), task.workspace(), task)  # type: ignore[arg-type]
    assert plan.topics == topics.DEPLOY_TOPICS and plan.attachments == () and plan.target is plan.scene is None
    assert plan.metadata["robot"] == "fake:arm" and plan.metadata["camera_width"] == "8"
