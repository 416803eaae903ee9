"""`SimRobot.world_state()` (robot/sim/_world_state.py), the snapshot the goal test reads, from real MuJoCo: a
dynamic world's gripper grasping and lifting its cube (examples/tasks/grip.toml) reports the cube held and
where it is, and the goal test says so; a kinematic cup task reports the cup's pose and no contacts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from demotape.robot.sim.robot import SimRobot
from demotape.robot.task.load import load_task
from demotape.robot.task.stages import ForceGoal, GraspGoal, PlaceGoal, Stage
from demotape.robot.task.world import WorldState, stage_met, task_stages
from demotape.robot.types import Twist

ROOT = Path(__file__).resolve().parents[2]
GRIP = load_task(ROOT / "examples" / "tasks" / "grip.toml")
DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # the flange's z down, its x along base x
LIFT = Stage("lift", GraspGoal("cube", lift_m=0.05))


STILL = Twist()


def _wait(sim: SimRobot, ticks: int, twist: Twist = STILL) -> None:
    for _ in range(ticks):
        sim.command(twist)


@pytest.fixture(scope="module")
def grasped() -> dict[str, WorldState]:
    """The grip task's world at each step of a grasp: open around the cube, closed on it, lifted 6 cm."""
    out: dict[str, WorldState] = {}
    with SimRobot(task=GRIP) as sim:
        sim.set_object("cube", (0.45, 0.0), 0.0)
        # The tool's axis is 5 cm along the flange's +y (base -y here): the fingertips 1.5 cm above the table,
        # open 3 cm either side of the cube's axis (the cube is 4 cm wide).
        sim.set_joints(sim.solve_ik(np.array([0.45, 0.05, 0.135]), DOWN))
        _wait(sim, 5)
        out["open"] = sim.world_state()
        sim.grip(1.0)  # closed at once: the fingers' setpoints move at the gripper's speed, not through the cube
        _wait(sim, 20)
        out["closed"] = sim.world_state()
        _wait(sim, 20, Twist(vz=-0.1))  # up: the flange's -z, 0.1 m/s for 2/3 s
        _wait(sim, 10)
        out["lifted"] = sim.world_state()
    return out


def test_a_gripper_around_the_cube_touches_nothing_and_reads_its_sensor(grasped: dict[str, WorldState]) -> None:
    w = grasped["open"]
    assert w.touching == frozenset() and w.held == frozenset()
    assert w.gripper == pytest.approx(0.06, abs=1e-3)
    assert w.wrench is not None and abs(w.wrench.fz) < 0.5
    x, y, z = w.objects["cube"].position
    assert (x, y) == pytest.approx((0.45, 0.0), abs=1e-4) and abs(z) < 1e-3


def test_the_gripper_closed_on_the_cube_holds_it_and_lifted_it_is_grasped(grasped: dict[str, WorldState]) -> None:
    closed, lifted = grasped["closed"], grasped["lifted"]
    for w in (closed, lifted):
        assert w.touching == frozenset({"cube"}) and w.held == frozenset({"cube"})
        assert w.gripper is not None and 0.03 < w.gripper < 0.04  # the cube's 4 cm, the pads pressed in
    assert not stage_met(LIFT, GRIP, closed)  # held but on the table
    x, y, z = lifted.objects["cube"].position
    assert (x, y) == pytest.approx((0.45, 0.0), abs=3e-3)
    assert z == pytest.approx(0.065, abs=0.01)  # lifted with the flange (0.2 - 0.135 m)
    assert abs(lifted.objects["cube"].yaw_rad) < math.radians(2)
    assert stage_met(LIFT, GRIP, lifted)
    assert not stage_met(Stage("high", GraspGoal("cube", lift_m=0.1)), GRIP, lifted)
    # The cube's weight (0.1 kg) now hangs on the sensor, tool0's z down: +0.98 N along it.
    assert lifted.wrench is not None and lifted.wrench.fz == pytest.approx(0.981, abs=0.25)
    press = Stage("press", ForceGoal("cube", 0.5, 1.5))
    assert stage_met(press, GRIP, lifted)  # touched, and ~1 N at the wrist
    assert not stage_met(Stage("p", PlaceGoal("cube", (0.45, 0.0), (0.1, 0.1))), GRIP, lifted)


def test_a_kinematic_cup_task_reports_the_cup_s_pose_and_no_contacts() -> None:
    cup = load_task("cup")
    with SimRobot(task=cup) as sim:
        sim.place_target((0.5, 0.05), math.radians(30.0))
        w = sim.world_state()
        assert dict(w.objects) == {"cup": ((0.5, 0.05, 0.0), math.radians(30.0))}
        assert (w.wrench, w.gripper, w.touching, w.held) == (None, None, frozenset(), frozenset())
        assert w.flange == sim.ee_pose()
        (goal,) = task_stages(cup)
        assert stage_met(goal, cup, w) is False  # the camera at home, not above the cup


def test_a_gripper_commanded_closed_at_once_stops_on_the_cube(grasped: dict[str, WorldState]) -> None:
    # 0.1 m/s a finger (robot/sim/physics.py, FINGER_SPEED): 1 cm each in 0.1 s, then the cube's 4 cm stops them
    # (the pads pressed in a few mm by the grip force); a setpoint that jumped drove them through it (~3 mm open)
    closed = grasped["closed"]
    assert closed.gripper is not None and 0.03 < closed.gripper < 0.04 and closed.held == {"cube"}
