"""The pick-and-place skills (robot/skills/pick.py, _grasp.py) teaching the built-in task pick-place in a real
dynamic sim: the scripted teacher's loop (its joystick model, the task's safety workspace and force limit, the
gripper's command as the recorder hands it on) from a few seeded starts and cube poses reaches every stage, and
it corrects as a person does when the cube is knocked on the way down, when a close misses, and when the cube
slips out while carried."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from demotape.robot.config import TeacherConfig
from demotape.robot.sim.robot import SimRobot
from demotape.robot.skills import skill_for
from demotape.robot.skills._grasp import (
    Grasper,
    GraspPhase,
    down_rotation,
    flange_for,
    nearest_face_yaw,
    tip_of,
)
from demotape.robot.skills.pick import CarrySkill, GraspSkill, PlaceSkill
from demotape.robot.skills.view import ViewSkill
from demotape.robot.task.load import load_task
from demotape.robot.task.world import ObjectPose, in_footprint
from demotape.robot.teacher import Phase, ScriptedTeacher
from demotape.robot.types import Observation

TASK = load_task("pick-place")
NOTHING = np.zeros((1, 1, 3), np.uint8)  # the skills never look at the image: the loop renders none
Hook = Callable[[SimRobot, ScriptedTeacher], None]


def _skill(teacher: ScriptedTeacher) -> object:
    return None if teacher._run is None else teacher._run.skill


def _grasper(teacher: ScriptedTeacher) -> Grasper | None:
    return getattr(_skill(teacher), "grasper", None)


def _demo(seed: int, cube: tuple[float, float, float], hook: Hook | None = None, seconds: float = 75.0) -> dict:
    """One demo of pick-place by the scripted teacher, the loop as `demotape record` runs it (but rendering no
    camera): the cube put at `cube` (x, y [m], yaw [deg]) first; `hook` called every tick. What came of it."""
    config = TASK.teacher_config(replace(TeacherConfig(), reposition_s=(1.0, 1.5)))
    out: dict = {"stages": [], "retries": 0}
    with SimRobot(task=TASK) as sim:
        sim.set_object("cube", cube[:2], math.radians(cube[2]))
        teacher = ScriptedTeacher(sim, TASK.workspace(), TASK.goal, config, seed=seed)
        ws, physics = TASK.workspace(), sim.physics
        assert physics is not None and ws.force is not None
        for _ in range(round(seconds * sim.rate_hz)):
            obs = Observation(
                sim.now_ns(),
                NOTHING,
                sim.ee_pose(),
                sim.joint_state(),
                wrench=physics.take_samples(),
                gripper=physics.opening(),
            )
            action = teacher.act(obs)
            if action.gripper is not None:
                sim.grip(action.gripper)
            retreat = ws.force.retreat(obs.wrench)
            out["force_limit"] = out.get("force_limit", 0) + (retreat is not None)
            safety = ws.safety_twist(obs.ee_pose)
            sim.command(safety + retreat if retreat is not None else action.twist + action.disturbance + safety)
            grasper = _grasper(teacher)
            if grasper is not None:
                out["retries"] = max(out["retries"], grasper.retries)
                out.setdefault("grasped_in", set()).add(type(_skill(teacher)).__name__)
                phases = out.setdefault("phases", [])
                if not phases or phases[-1] != grasper.phase.value:
                    phases.append(grasper.phase.value)
                if grasper.phase is GraspPhase.LIFT:
                    out["square_deg"] = _off_square(sim, teacher)
            if teacher._run is not None:
                names = [r.name for r in teacher._run.tracker.records if r.end_ns is not None]
                out["stages"] = max(out["stages"], names, key=len)
            if hook is not None:
                hook(sim, teacher)
            if teacher.demos_started and teacher.phase is Phase.REPOSITION:
                break  # the demo ended: done, or given up on
        out["succeeded"], out["started"] = teacher.demos_succeeded, teacher.demos_started
        out["cube"] = sim.world_state().objects["cube"]
        out["world"] = sim.world_state()
    return out


def _off_square(sim: SimRobot, teacher: ScriptedTeacher) -> float:
    """How far the fingers' closing axis (the flange's x) is from square to the cube's faces now [deg]."""
    rot = sim.ee_rotation()
    d = math.degrees(math.atan2(rot[1, 0], rot[0, 0]) - sim.world_state().objects["cube"].yaw_rad)
    return abs((d + 45.0) % 90.0 - 45.0)


def _in_bin(out: dict) -> bool:
    bin_ = next(o for o in TASK.objects if o.name == "bin")
    x, y, _ = out["cube"].position
    return in_footprint(bin_, out["world"].objects["bin"], x, y, 0.0) and "cube" not in out["world"].held


@pytest.mark.parametrize(
    ("seed", "cube"), [(0, (0.45, -0.06, 0.0)), (3, (0.39, -0.13, 40.0)), (7, (0.51, -0.01, -35.0))]
)
def test_the_teacher_picks_the_cube_and_puts_it_in_the_bin_through_every_stage(
    seed: int, cube: tuple[float, float, float]
) -> None:
    out = _demo(seed, cube)
    assert out["succeeded"] == 1 and out["stages"] == ["grasp", "over-bin", "in-bin"]
    assert _in_bin(out)
    assert out["retries"] == 0 and out["force_limit"] == 0
    assert out["phases"] == ["approach", "descend", "close", "lift"] and out["square_deg"] < 5.0


class _Once:
    """A hook that does `act` to the sim the first tick `when` holds."""

    def __init__(self, when: Callable[[SimRobot, ScriptedTeacher], bool], act: Callable[[SimRobot], None]) -> None:
        self.when, self.act, self.done = when, act, False

    def __call__(self, sim: SimRobot, teacher: ScriptedTeacher) -> None:
        if not self.done and self.when(sim, teacher):
            self.act(sim)
            self.done = True


def _phase_is(phase: Phase, below_z: float = 1.0) -> Callable[[SimRobot, ScriptedTeacher], bool]:
    def when(sim: SimRobot, teacher: ScriptedTeacher) -> bool:
        grasper = _grasper(teacher)
        return grasper is not None and grasper.phase is phase and float(sim.ee_position()[2]) < below_z

    return when


def test_a_cube_knocked_and_turned_on_the_way_down_is_approached_again_square_to_its_new_faces() -> None:
    # the fingertips still above its top (the flange under 19.5 cm: they start down at 21)
    hook = _Once(_phase_is(GraspPhase.DESCEND, 0.195), lambda sim: sim.set_object("cube", (0.48, -0.04), 0.5))
    out = _demo(1, (0.45, -0.07, 0.0), hook)
    assert hook.done and out["retries"] == 1
    assert out["phases"] == ["approach", "descend", "approach", "descend", "close", "lift"]
    assert out["square_deg"] < 5.0  # turned 29 degrees: the fingers turned with it
    assert out["succeeded"] == 1 and out["stages"] == ["grasp", "over-bin", "in-bin"] and _in_bin(out)


def test_a_close_on_nothing_opens_rises_and_grasps_again_where_the_cube_is() -> None:
    hook = _Once(_phase_is(GraspPhase.CLOSE), lambda sim: sim.set_object("cube", (0.40, -0.13), 0.2))
    out = _demo(2, (0.48, -0.03, 10.0), hook)
    assert hook.done and out["retries"] == 1
    assert out["phases"] == ["approach", "descend", "close", "reopen", "approach", "descend", "close", "lift"]
    assert out["succeeded"] == 1 and out["stages"] == ["grasp", "over-bin", "in-bin"] and _in_bin(out)


def test_a_cube_that_slips_out_while_carried_is_grasped_again_where_it_fell_and_put_in_the_bin() -> None:
    def carrying(sim: SimRobot, teacher: ScriptedTeacher) -> bool:
        return isinstance(_skill(teacher), CarrySkill) and float(sim.ee_position()[2]) > 0.26

    hook = _Once(carrying, lambda sim: sim.set_object("cube", (0.42, -0.1), -0.4))  # out of the fingers, on the table
    out = _demo(4, (0.46, -0.05, -20.0), hook)
    assert hook.done and out["grasped_in"] == {"GraspSkill", "CarrySkill"}
    assert out["phases"] == ["approach", "descend", "close", "lift", "approach", "descend", "close", "lift"]
    assert out["square_deg"] < 5.0
    assert out["succeeded"] == 1 and out["stages"] == ["grasp", "over-bin", "in-bin"] and _in_bin(out)


def test_the_fingers_turn_the_least_to_be_square_to_a_box_s_faces() -> None:
    flat = down_rotation(0.0)
    assert math.degrees(nearest_face_yaw(math.radians(80.0), flat)) == pytest.approx(-10.0)
    assert math.degrees(nearest_face_yaw(math.radians(-44.0), flat)) == pytest.approx(-44.0)
    assert math.degrees(nearest_face_yaw(math.radians(46.0), flat)) == pytest.approx(-44.0)
    assert math.degrees(nearest_face_yaw(math.radians(10.0), down_rotation(math.radians(170.0)))) == pytest.approx(
        190.0
    )
    rot = down_rotation(math.radians(30.0))
    assert rot @ rot.T == pytest.approx(np.eye(3)) and np.linalg.det(rot) == pytest.approx(1.0)
    assert rot[:, 2] == pytest.approx([0.0, 0.0, -1.0])
    assert TASK.tool is not None
    tip = np.array([0.45, -0.06, 0.015])
    flange = flange_for(tip, rot, TASK.tool)
    assert tip_of(flange, rot, TASK.tool) == pytest.approx(tip)
    assert flange[2] == pytest.approx(0.135)  # the fingers 12 cm long, straight down
    assert float(np.hypot(*(flange - tip)[:2])) == pytest.approx(0.05)  # the tool 5 cm off the flange's axis


def test_the_bin_s_footprint_is_its_floor_inside_the_walls() -> None:
    bin_ = next(o for o in TASK.objects if o.name == "bin")
    pose = ObjectPose((*bin_.position, 0.0), 0.0)  # where the spec puts it
    assert bin_.parts[0].name == "body" and bin_.parts[0].size == (0.18, 0.18, 0.01)
    assert in_footprint(bin_, pose, 0.45 + 0.089, 0.2 - 0.089, 0.0)  # just inside a corner
    assert not in_footprint(bin_, pose, 0.45, 0.2 - 0.095, 0.0)  # on the near wall
    assert not in_footprint(bin_, pose, 0.45 + 0.095, 0.2, 0.0)  # on the front wall


def test_each_stage_of_a_gripper_task_gets_its_skill() -> None:
    grasp, over, place = TASK.stages
    assert isinstance(skill_for(grasp, TASK), GraspSkill)
    assert isinstance(skill_for(over, TASK), CarrySkill)  # a view stage after a grasp carries
    assert isinstance(skill_for(place, TASK), PlaceSkill)
    stack = load_task("examples/tasks/stack.toml")
    assert isinstance(skill_for(stack.stages[0], stack), ViewSkill)  # a view stage before any grasp looks
