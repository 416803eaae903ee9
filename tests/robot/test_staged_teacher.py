"""The scripted teacher on a staged task (robot/skills/): each demo taught stage by stage by the stage's skill,
ended a tick after the last stage's goal held (so the session's stage events see it end), the arm raised before
the scene is reset between demos; a stage without a skill refused in one line naming it."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import pytest

from demotape.recorder import RecordConfig, read_session, record_session
from demotape.robot import RobotError
from demotape.robot.skills import skill_for
from demotape.robot.task.load import load_task
from tests._tasks import view_stage

ROOT = Path(__file__).resolve().parents[2]
STACK = ROOT / "examples" / "tasks" / "stack.toml"

# Two view stages in a row: the camera 30 cm above the cube, then 20 cm above it.
VIEWS = view_stage("high", 0.3, 0.27, 0.33, time_limit_s=25.0) + view_stage("low", 0.2, 0.17, 0.23, time_limit_s=25.0)


def _views_task(tmp_path: Path) -> Path:
    """stack.toml with its three stages replaced by the two view stages."""
    text = STACK.read_text()
    text = re.sub(r"\n\[\[stage\]\].*?(?=\n# The trial's camera goal)", "", text, flags=re.S)
    path = tmp_path / "views.toml"
    path.write_text(text.replace("# The trial's camera goal", VIEWS + "\n# The trial's camera goal", 1))
    return path


def test_the_teacher_teaches_each_stage_in_order_and_ends_after_the_last(tmp_path: Path) -> None:
    task = _views_task(tmp_path)
    done = record_session(RecordConfig(out_dir=tmp_path / "rec", minutes=1.0, camera_size=32, task=str(task)))
    session = read_session(done.path)
    events = [json.loads(p) for p in session.topics["/events"].payloads]
    staged = [(e["kind"], e["message"].split(" in ")[0]) for e in events if e["kind"].startswith("stage_")]
    assert done.demos >= 2
    first = staged[:4]
    assert first == [("stage_start", "high"), ("stage_done", "high"), ("stage_start", "low"), ("stage_done", "low")]
    # every demo but one cut off by the session's end reached both stages
    assert sum(k == "stage_done" and n == "low" for k, n in staged) >= done.demos - 1
    # the gripper stays open through view stages: its command is on the session, 0 throughout
    assert set(session.topics["/gripper/command"].values[:, 0].tolist()) == {0.0}


def test_a_stage_without_a_skill_is_refused_naming_it(tmp_path: Path) -> None:
    task = replace(load_task(STACK), tool=None)  # a grasp is taught with a gripper only (robot/skills/pick.py)
    lift = next(s for s in task.stages if s.kind == "grasp")
    with pytest.raises(RobotError, match="no scripted teacher for stage 'lift' \\(kind grasp, tool none\\)"):
        skill_for(lift, task)
