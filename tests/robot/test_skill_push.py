"""The push skill (robot/skills/push.py) teaching the built-in push task in a real dynamic sim: the scripted
teacher's joystick steers to the skill's aim, the safety workspace and the force limit apply as the control
loop applies them, and the one goal test (`StageTracker`) says when the block is in the square."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from demotape.robot import SimConfig, SimRobot
from demotape.robot.skills import skill_for
from demotape.robot.skills.push import PushSkill, paddle_rotation
from demotape.robot.task.load import builtin_text, load_task
from demotape.robot.task.spec import Task
from demotape.robot.task.world import stage_met
from demotape.robot.teacher import Phase, ScriptedTeacher

PUSH_HEIGHT_M = 0.12 + 0.02  # the flange below this: the paddle at the block's side (push.toml's tool length)


@dataclass
class _Demo:
    done: bool
    seconds: float  # the demo's length [s]
    descents: int  # how often the paddle came down to the block's side (1: no correction)
    force_limits: int  # ticks the wrench was over the force limit
    block: tuple[float, float, float]  # x, y [m], yaw [deg] at the end


def _task(tmp_path: Path) -> Task:
    """The push task without its scene camera (not read by the teacher; rendering it would take most of the
    test's time)."""
    text = re.sub(r"\n\[\[camera\]\].*?\n\n", "\n", builtin_text("push"), count=1, flags=re.S)
    path = tmp_path / "push.toml"
    path.write_text(text)
    task = load_task(path)
    assert task.cameras == () and task.stages == load_task("push").stages
    return task


def _demo(task: Task, seed: int, nudge: tuple[float, float, float] | None = None) -> _Demo:
    """One demo from a seeded start: the block put within its movable range, the flange 10 cm over it; with
    `nudge` (dx, dy [m], turn [deg]), the block moved by it once it has been pushed 4 cm."""
    rng = np.random.default_rng(seed)
    mov = task.target.movable
    assert mov is not None and mov.x and mov.y and mov.yaw_deg
    start = (float(rng.uniform(*mov.x)), float(rng.uniform(*mov.y)))
    ws = task.workspace()
    config = replace(task.teacher_config(), reposition_s=(0.0, 0.0))  # the demo starts where the arm is
    with SimRobot(SimConfig(camera_width=32, camera_height=32), task=task) as sim:
        sim.set_object("block", start, math.radians(float(rng.uniform(*mov.yaw_deg))))
        over = np.array([start[0] + rng.uniform(-0.05, 0.0), start[1] + rng.uniform(-0.05, 0.05), 0.16 + 0.12])
        sim.set_joints(sim.solve_ik(over, paddle_rotation(np.array([1.0, 0.0, 0.0]))))
        teacher = ScriptedTeacher(sim, ws, task.goal, config, seed=seed)
        descents, low, force, ticks = 0, False, 0, 0
        while ticks < 40 * 30:  # 40 s at most
            ticks += 1
            obs = sim.observe()
            action = teacher.act(obs)
            if teacher.phase is Phase.REPOSITION:
                break
            retreat = None if ws.force is None else ws.force.retreat(obs.wrench)
            force += retreat is not None
            sim.command(ws.safety_twist(obs.ee_pose) + (retreat if retreat is not None else action.twist))
            z = sim.ee_position()[2]
            descents += int(z < PUSH_HEIGHT_M and not low)
            low = bool(z < PUSH_HEIGHT_M) if not low else bool(z < PUSH_HEIGHT_M + 0.03)
            pos, yaw = sim.object_pose("block")
            if nudge is not None and pos[0] > start[0] + 0.04:
                sim.set_object("block", (pos[0] + nudge[0], pos[1] + nudge[1]), yaw + math.radians(nudge[2]))
                nudge = None
        pos, yaw = sim.object_pose("block")
        done = teacher.demos_succeeded == 1 and stage_met(task.stages[0], task, sim.world_state())  # still there
    return _Demo(done, ticks / 30, descents, force, (float(pos[0]), float(pos[1]), math.degrees(yaw)))


def test_the_push_task_s_place_stage_is_taught_by_the_push_skill() -> None:
    task = load_task("push")
    assert [s.kind for s in task.stages] == ["place"] and task.tool is not None and task.tool.kind == "pusher"
    assert isinstance(skill_for(task.stages[0], task), PushSkill)


@pytest.mark.parametrize("seed", [1, 2])
def test_the_skill_pushes_the_block_into_the_square_in_one_push(tmp_path: Path, seed: int) -> None:
    demo = _demo(_task(tmp_path), seed)
    x, y, yaw = demo.block
    assert demo.done, demo
    assert abs(x - 0.55) <= 0.025 and abs(y) <= 0.025 and abs(yaw) <= 15.0, demo
    assert demo.descents == 1 and demo.force_limits == 0, demo
    assert demo.seconds < 25.0, demo


def test_a_block_knocked_off_the_line_mid_push_is_pushed_again_from_behind(tmp_path: Path) -> None:
    demo = _demo(_task(tmp_path), 3, nudge=(0.015, 0.03, 20.0))
    x, y, yaw = demo.block
    assert demo.done, demo
    assert demo.descents >= 2, demo  # it backed off, lifted and came down behind the block on the new line
    assert abs(x - 0.55) <= 0.025 and abs(y) <= 0.025 and abs(yaw) <= 15.0, demo
