"""The judge of a staged trial (lab/_judge.py: `StageJudge`) on real MuJoCo worlds: examples/tasks/stack.toml's
stages met by hand at known ticks (the arm set at the view, the cube grasped, lifted, carried and let go on the
tray; a cube put in a region with `set_object`), a stage over its time limit, and the stall rule: at rest away
from the current stage's goal stalls, at rest while its goal holds (a force held still) does not."""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from demotape.lab._judge import StageJudge, StageOutcome
from demotape.recorder import LoopStats
from demotape.robot.sim.robot import SimRobot
from demotape.robot.task.load import load_task, task_from_dict
from demotape.robot.task.spec import Task
from demotape.robot.task.stages import ForceGoal, GraspGoal, Stage
from demotape.robot.types import Twist
from tests._tasks import view_stage

ROOT = Path(__file__).resolve().parents[2]
STACK_PATH = ROOT / "examples" / "tasks" / "stack.toml"
STACK = load_task(STACK_PATH)
DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # the flange's z down, its x along base x
VIEW = np.array([0.45, 0.0, 0.29])  # the flange 25 cm above the cube's top, on its axis: stack's above-cube view
STILL = Twist()
GRASP = np.array([0.45, 0.05, 0.135])  # the fingers open either side of the cube (the tool 5 cm along flange +y)


def staged(stages_toml: str, name: str = "stack-part") -> Task:
    """examples/tasks/stack.toml with other `[[stage]]` tables (its rig, scene, goal and poses)."""
    text = STACK_PATH.read_text()
    head, rest = text.split("# The stages, in order", 1)
    tail = rest.split("# The trial's camera goal", 1)[1]
    raw = tomllib.loads(f"{head}{stages_toml}\n# {tail}")
    raw["name"] = name
    return task_from_dict(raw)


ABOVE = view_stage("above-cube", 0.25, 0.15, 0.35)
ASIDE = (
    ABOVE
    + """
[[stage]]
name = "aside"
kind = "place"
target = "cube"
center = [0.45, -0.1]
size = [0.06, 0.06]
hold_s = 0.2
time_limit_s = 2.0
"""
)


class _Run:
    """Feeds a judge the world of each tick as the trial does: taken as the tick is imaged, then the arm moves."""

    def __init__(self, sim: SimRobot, judge: StageJudge) -> None:
        self.sim, self.judge, self.ticks = sim, judge, 0
        self.ended_at: int | None = None  # the tick `done` first said True

    def wait(self, ticks: int, twist: Twist = STILL) -> None:
        for _ in range(ticks):
            self.ticks += 1
            if self.judge.done(self.sim.now_ns(), self.sim.world_state()) and self.ended_at is None:
                self.ended_at = self.ticks
            self.sim.command(twist)

    def verdict_stats(self) -> LoopStats:
        return LoopStats(self.ticks, 0, 0, 0, 0, 30.0, np.zeros(self.ticks), False, self.ended_at is not None)


def test_a_pick_and_place_by_hand_meets_the_stages_in_order_and_succeeds() -> None:
    with SimRobot(task=STACK) as sim:
        run = _Run(sim, StageJudge(STACK, sim.rate_hz, stall_s=1.0))
        sim.set_joints(sim.solve_ik(VIEW, DOWN))
        run.wait(5)
        assert run.judge.tracker.current == 0  # the view held 5 ticks of its 6 (0.2 s at 30 Hz)
        run.wait(1)
        assert run.judge.tracker.current == 1 and run.judge.stopped_at == "lift"
        sim.set_joints(sim.solve_ik(GRASP, DOWN))
        run.wait(5)
        sim.grip(1.0)
        run.wait(20)  # the fingers close on the cube (0.1 m/s): held, but on the table
        assert run.judge.tracker.current == 1
        run.wait(20, Twist(vz=-0.1))  # up 6.7 cm: lifted 5 cm after 15 ticks, the hold's 15 ticks later
        run.wait(15)
        assert run.judge.tracker.current == 2
        run.wait(60, Twist(vy=-0.1))  # carried 20 cm to base +y, over the tray: held, so not placed
        run.wait(15, Twist(vz=0.1))  # down 5 cm, the cube just above the tray
        run.wait(10)
        assert run.judge.tracker.current == 2  # over the tray and at rest, but held: not placed
        sim.grip(0.0)
        run.wait(40)  # it drops onto the tray as the fingers open, and the place goal holds
        assert run.ended_at is not None and run.ticks - 40 + 15 < run.ended_at < run.ticks  # after its hold
        verdict = run.judge.verdict(run.verdict_stats())
    assert verdict.success and verdict.stalled_s is None and run.judge.stopped_at is None
    assert run.judge.stopped_by is None
    view, lift, place = run.judge.stages()
    assert view.time_s is not None and lift.time_s is not None and place.time_s is not None and run.ended_at
    assert view == StageOutcome("above-cube", "view", True, pytest.approx(5 / 30))
    assert lift.reached and 50 / 30 < lift.time_s < 60 / 30
    assert place.reached and place.kind == "place" and 100 / 30 < place.time_s < 120 / 30
    # The stages' times add up to the trial's: the first starts at its first tick, each next where one ended.
    assert view.time_s + lift.time_s + place.time_s == pytest.approx((run.ended_at - 1) / 30)


def test_a_cube_put_in_its_region_at_a_known_tick_ends_the_stage_its_hold_later() -> None:
    task = staged(ASIDE)
    with SimRobot(task=task) as sim:
        run = _Run(sim, StageJudge(task, sim.rate_hz))
        sim.set_joints(sim.solve_ik(VIEW, DOWN))
        run.wait(16)  # above-cube done at tick 6; the cube still where it was, outside the region
        assert run.judge.tracker.current == 1 and run.ended_at is None
        sim.set_object("cube", (0.45, -0.1), 0.0)
        run.wait(10)
    assert run.ended_at == 22  # in the region from tick 17: its 6 hold ticks end at tick 22
    assert [s.time_s for s in run.judge.stages()] == pytest.approx([5 / 30, 16 / 30])


def test_a_stage_over_its_time_limit_stops_the_trial_there() -> None:
    task = staged(ASIDE)
    with SimRobot(task=task) as sim:
        run = _Run(sim, StageJudge(task, sim.rate_hz))
        sim.set_joints(sim.solve_ik(VIEW, DOWN))
        run.wait(90)
        verdict = run.judge.verdict(run.verdict_stats())
    # aside starts at tick 6's stamp; 2 s later (tick 66) it is at its limit, one tick more is over it.
    assert run.ended_at == 67 and not verdict.success and verdict.stalled_s is None
    assert run.judge.stopped_at == "aside" and run.judge.stopped_by == "time_limit"
    assert run.judge.stages()[1] == StageOutcome("aside", "place", False, None)


def test_at_rest_away_from_the_stage_goal_stalls_and_at_rest_on_a_held_force_does_not() -> None:
    # Lift the cube, then hold it still: its weight (~1 N) on the wrist while the fingers touch it is the
    # force goal, held for 2 s with the arm at rest, twice the stall window: no stall, the stage done.
    weigh = Stage("weigh", ForceGoal("cube", 0.5, 1.5, hold_s=2.0))
    task = replace(STACK, stages=(Stage("lift", GraspGoal("cube", 0.05, hold_s=0.2)), weigh))
    with SimRobot(task=task) as sim:
        run = _Run(sim, StageJudge(task, sim.rate_hz, stall_s=1.0))
        sim.set_joints(sim.solve_ik(GRASP, DOWN))
        run.wait(5)
        sim.grip(1.0)
        run.wait(20)
        run.wait(20, Twist(vz=-0.1))
        run.wait(90)
        lifted = run.judge.verdict(run.verdict_stats())
    assert lifted.success and not run.judge.stalled
    assert run.judge.stages()[1].time_s == pytest.approx(59 / 30)  # its 60 hold ticks from its start
    # The same arm at rest with the gripper open: the lift's goal never holds, the window fills in 30 ticks.
    with SimRobot(task=task) as sim:
        run = _Run(sim, StageJudge(task, sim.rate_hz, stall_s=1.0))
        sim.set_joints(sim.solve_ik(GRASP, DOWN))
        run.wait(60)
        stalled = run.judge.verdict(run.verdict_stats()._replace(ticks=run.ended_at))
    assert run.ended_at == 30 and not stalled.success and stalled.stalled_s == pytest.approx(1.0)
    assert run.judge.stopped_at == "lift" and run.judge.stopped_by == "stall"
