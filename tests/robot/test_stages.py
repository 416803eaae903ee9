"""The one goal test (robot/task/stages.py): each goal kind exact at its tolerances, with objects put by hand just
inside and just outside each edge, and the stage tracker's order, hold and time limit; the view goal is today's
test, bit for bit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from demotape.robot.task.goal import at_goal
from demotape.robot.task.load import load_task
from demotape.robot.task.stages import ForceGoal, GraspGoal, PlaceGoal, Stage
from demotape.robot.task.world import ObjectPose, StageTracker, WorldState, stage_met, task_stages
from demotape.robot.types import Pose, Wrench

ROOT = Path(__file__).resolve().parents[2]
STACK = load_task(ROOT / "examples" / "tasks" / "stack.toml")
FLANGE = Pose(0.45, 0.05, 0.3, 1.0, 0.0, 0.0, 0.0)
EPS = 1e-6  # a micrometre, or a micro-degree, or a micronewton past the edge
TRAY = ObjectPose((0.45, 0.2, 0.0), 0.0)


def world(
    cube: tuple[float, float, float] = (0.45, 0.0, 0.0),
    yaw_rad: float = 0.0,
    tray: ObjectPose = TRAY,
    wrench: Wrench | None = None,
    touching: frozenset[str] = frozenset(),
    held: frozenset[str] = frozenset(),
) -> WorldState:
    """The stack task's world with the cube and the tray where a test puts them."""
    objects = {"cube": ObjectPose(cube, yaw_rad), "tray": tray}
    return WorldState(objects, FLANGE, wrench, 0.04, touching, held)


def met(goal: PlaceGoal | ForceGoal | GraspGoal, w: WorldState) -> bool:
    return stage_met(Stage("s", goal), STACK, w)


REGION = PlaceGoal("cube", center=(0.5, 0.1), size=(0.1, 0.06), tolerance_m=0.02)
# The region's edges with the tolerance: x in [0.43, 0.57], y in [0.05, 0.15] m.
EDGES = [
    ((0.57 - EPS, 0.1), True),
    ((0.57 + EPS, 0.1), False),
    ((0.43 + EPS, 0.1), True),
    ((0.43 - EPS, 0.1), False),
    ((0.5, 0.15 - EPS), True),
    ((0.5, 0.15 + EPS), False),
    ((0.5, 0.05 + EPS), True),
    ((0.5, 0.05 - EPS), False),
]


@pytest.mark.parametrize(("xy", "inside"), EDGES)
def test_a_place_region_s_edges_count_up_to_its_tolerance_and_not_beyond(xy: tuple[float, float], inside: bool) -> None:
    assert met(REGION, world((*xy, 0.0))) is inside


def test_a_place_on_the_table_needs_the_object_resting_and_let_go() -> None:
    assert met(REGION, world((0.5, 0.1, 0.01 - EPS)))
    assert not met(REGION, world((0.5, 0.1, 0.01 + EPS)))  # above the table: carried, falling
    assert not met(REGION, world((0.5, 0.1, 0.0), held=frozenset({"cube"})))


@pytest.mark.parametrize(
    ("goal_deg", "cube_deg", "inside"),
    [
        (30.0, 45.0 - EPS, True),
        (30.0, 45.0 + EPS, False),
        (30.0, 15.0 + EPS, True),
        (30.0, 15.0 - EPS, False),
        (170.0, -176.0, True),  # 14 degrees across the half turn
        (170.0, -174.0, False),  # 16
        (-170.0, 176.0, True),
    ],
)
def test_a_place_yaw_counts_within_its_tolerance_across_the_half_turn(
    goal_deg: float, cube_deg: float, inside: bool
) -> None:
    goal = PlaceGoal("cube", center=(0.5, 0.1), size=(0.1, 0.06), yaw_deg=goal_deg, yaw_tolerance_deg=15.0)
    assert met(goal, world((0.5, 0.1, 0.0), math.radians(cube_deg))) is inside
    free = PlaceGoal("cube", center=(0.5, 0.1), size=(0.1, 0.06))  # no yaw_deg: any turn counts
    assert met(free, world((0.5, 0.1, 0.0), math.radians(cube_deg)))


@pytest.mark.parametrize(
    ("symmetry", "cube_deg", "inside"),
    [
        (4, 90.0 - 15.0 + EPS, True),  # a square block: 90 degrees is the same block, 15 off it counts
        (4, 90.0 - 15.0 - EPS, False),
        (4, -104.0, True),  # 14 off -90
        (4, 45.0, False),  # the farthest from every turn
        (2, 180.0 - 14.0, True),  # a rectangular one: only the half turn is the same
        (2, 90.0, False),
        (None, 90.0, False),
    ],
)
def test_a_place_yaw_with_symmetry_counts_to_the_nearest_equivalent_turn(
    symmetry: int | None, cube_deg: float, inside: bool
) -> None:
    goal = PlaceGoal("cube", center=(0.5, 0.1), size=(0.1, 0.06), yaw_deg=0.0, yaw_symmetry=symmetry)
    assert met(goal, world((0.5, 0.1, 0.0), math.radians(cube_deg))) is inside


ON_TRAY = PlaceGoal("cube", inside="tray", tolerance_m=0.01)  # the tray: 16 cm square, half 8 cm, 1 cm over


@pytest.mark.parametrize(
    ("tray_yaw_deg", "along_m", "inside"),
    [(0.0, 0.09 - EPS, True), (0.0, 0.09 + EPS, False), (45.0, 0.09 - EPS, True), (45.0, 0.09 + EPS, False)],
)
def test_inside_another_object_is_its_footprint_in_its_own_frame(
    tray_yaw_deg: float, along_m: float, inside: bool
) -> None:
    yaw = math.radians(tray_yaw_deg)
    tray = ObjectPose((0.45, 0.2, 0.0), yaw)
    cube = (0.45 + along_m * math.cos(yaw), 0.2 + along_m * math.sin(yaw), 0.01)  # along the tray's own x
    assert met(ON_TRAY, world(cube, tray=tray)) is inside
    # 10 cm along the base x: past the square tray's edge, but within the turned one's (its corner is 12.7 cm out)
    assert met(ON_TRAY, world((0.55, 0.2, 0.01), tray=tray)) is (tray_yaw_deg == 45.0)


def test_inside_another_object_is_at_or_above_its_base_and_let_go() -> None:
    raised = ObjectPose((0.45, 0.2, 0.02), 0.0)
    assert met(ON_TRAY, world((0.45, 0.2, 0.02), tray=raised))
    assert not met(ON_TRAY, world((0.45, 0.2, 0.02 - EPS), tray=raised))
    assert not met(ON_TRAY, world((0.45, 0.2, 0.03), tray=raised, held=frozenset({"cube"})))


PRESS = ForceGoal("tray", min_n=8.0, max_n=12.0)
TOUCH = frozenset({"tray"})


@pytest.mark.parametrize(
    ("wrench", "inside"),
    [
        (Wrench(fz=-8.0), True),
        (Wrench(fz=-(8.0 - EPS)), False),
        (Wrench(fz=12.0), True),
        (Wrench(fz=12.0 + EPS), False),
        (Wrench(fx=6.0, fy=8.0), True),  # the magnitude: 10 N
        (Wrench(fx=7.0, fy=7.0, fz=7.0), False),  # 12.12 N
        (Wrench(fz=-10.0, tx=50.0), True),  # torques do not count
    ],
)
def test_a_force_goal_is_the_wrench_s_magnitude_within_its_bounds(wrench: Wrench, inside: bool) -> None:
    assert met(PRESS, world(wrench=wrench, touching=TOUCH)) is inside


def test_a_force_goal_needs_the_named_object_touched_and_a_reading() -> None:
    assert not met(PRESS, world(wrench=Wrench(fz=-10.0), touching=frozenset({"cube"})))
    assert not met(PRESS, world(wrench=Wrench(fz=-10.0)))
    assert not met(PRESS, world(wrench=None, touching=TOUCH))


def test_a_grasp_is_held_by_both_fingers_and_lifted_its_height() -> None:
    lift = GraspGoal("cube", lift_m=0.05)
    held = frozenset({"cube"})
    assert met(lift, world((0.45, 0.0, 0.05 + EPS), held=held))
    assert met(lift, world((0.45, 0.0, 0.05), held=held))
    assert not met(lift, world((0.45, 0.0, 0.05 - EPS), held=held))
    assert not met(lift, world((0.45, 0.0, 0.2), touching=held))  # one finger, or the palm: not held


def test_the_view_stage_of_a_task_without_stages_is_its_goal_bit_for_bit() -> None:
    cup = load_task("cup")
    (stage,) = task_stages(cup)
    assert (stage.name, stage.kind, stage.goal, stage.time_limit_s) == ("goal", "view", cup.goal, 60.0)
    x, y = cup.target.position
    rng = np.random.default_rng(0)
    answers = set()
    for _ in range(200):  # poses near the goal, either side of its tolerances
        p = cup.goal.aim(np.array([x, y, 0.0])) + rng.normal(0.0, 0.02, 3)
        q = rng.normal(0.0, 0.06, 4) + np.array([1.0, 0.0, 0.0, 0.0])
        q /= np.linalg.norm(q)
        pose = Pose(*(float(v) for v in p), *(float(v) for v in q))
        w = WorldState({"cup": ObjectPose((x, y, 0.0), 0.0)}, pose)
        answer = at_goal(pose, np.array([x, y, 0.0]), cup.goal, 0.0)
        assert stage_met(stage, cup, w) is answer
        answers.add(answer)
    assert answers == {True, False}


def test_a_place_stage_in_the_stack_example_reads_the_tray() -> None:
    names = [(s.name, s.kind) for s in task_stages(STACK)]
    assert names == [("above-cube", "view"), ("lift", "grasp"), ("on-tray", "place")]


# The tracker: two stages, A (a place on the table, held 0.5 s) then B (a press on the tray, 1 s, within 2 s).
A = Stage("a", PlaceGoal("cube", center=(0.45, 0.0), size=(0.05, 0.05), hold_s=0.5))
B = Stage("b", ForceGoal("tray", 8.0, 12.0, hold_s=1.0), time_limit_s=2.0)
PLACED, PRESSED = world(), world(wrench=Wrench(fz=-10.0), touching=TOUCH)
AWAY = world((0.2, 0.0, 0.0))
PLACED_AND_PRESSED = world(wrench=Wrench(fz=-10.0), touching=TOUCH)
MS = 1_000_000


def _feed(t: StageTracker, worlds: list[WorldState], start_ms: int = 0) -> list[str | None]:
    """Feeds `worlds` at 10 Hz from `start_ms`; the stage name after each update (None: done or failed)."""
    out = []
    for i, w in enumerate(worlds):
        stage = t.update((start_ms + 100 * i) * MS, w)
        out.append(None if stage is None else stage.name)
    return out


def test_the_tracker_steps_through_the_stages_in_order_each_held_its_hold_ticks() -> None:
    # At 10 Hz a 0.5 s hold is 5 updates in a row (goal.hold_ticks), 1 s is 10.
    t = StageTracker(STACK, 10.0, (A, B))
    assert t.update(0, PRESSED) is A  # B's goal holds too, but A comes first (and A holds here: 1 of 5)
    assert _feed(t, [PLACED] * 4, 100) == ["a", "a", "a", "b"]  # A's 5th update at 400 ms: B starts then
    assert t.records[0].end_ns == 400 * MS and t.records[1].start_ns == 400 * MS
    assert _feed(t, [PLACED_AND_PRESSED] * 10, 500) == ["b"] * 9 + [None]  # B's 10th at 1400 ms
    assert t.done and not t.failed and t.stage is None and t.stopped_at is None
    assert [(r.name, r.start_ns, r.end_ns) for r in t.records] == [("a", 0, 400 * MS), ("b", 400 * MS, 1400 * MS)]


def test_a_broken_hold_starts_again_and_a_stage_past_its_time_limit_fails_the_run_there() -> None:
    t = StageTracker(STACK, 10.0, (A, B))
    assert _feed(t, [PLACED] * 4 + [AWAY] + [PLACED] * 5) == ["a"] * 9 + ["b"]  # 4, broken, then 5: at 900 ms
    assert t.records[1].start_ns == 900 * MS
    assert _feed(t, [AWAY] * 20, 1000) == ["b"] * 20  # 2.0 s into B at 2900 ms: at its limit, not past it
    assert t.update(2901 * MS, AWAY) is None
    assert t.failed and not t.done and t.stopped_at == "b" and t.records[1].end_ns is None
    assert t.update(3000 * MS, PLACED_AND_PRESSED) is None and t.stopped_at == "b"  # a failed run stays failed


def test_the_one_stage_of_today_s_task_ends_on_the_teacher_s_hold_ticks() -> None:
    cup = load_task("cup")
    t = StageTracker(cup, 30.0)
    assert [s.name for s in t.stages] == ["goal"] and t.stage is not None and t.stopped_at is None
    x, y = cup.target.position
    at = cup.goal.aim(np.array([x, y, 0.0]))
    w = WorldState({"cup": ObjectPose((x, y, 0.0), 0.0)}, Pose(*(float(v) for v in at), 1.0, 0.0, 0.0, 0.0))
    ends = [t.update(round(k * 1e9 / 30), w) for k in range(12)]
    assert ends[:11] == [t.stages[0]] * 11 and ends[11] is None  # hold_ticks(0.4, 30) = 12


def test_a_hold_of_zero_ends_a_stage_on_its_first_snapshot_and_the_next_is_tested_on_it() -> None:
    now = Stage("now", PlaceGoal("cube", center=(0.45, 0.0), size=(0.05, 0.05), hold_s=0.0))
    also = Stage("also", ForceGoal("tray", 8.0, 12.0, hold_s=0.0))
    t = StageTracker(STACK, 30.0, (now, also))
    assert t.update(7, AWAY) is now  # a hold of 0 still needs the goal once
    assert t.update(8, PLACED_AND_PRESSED) is None and t.done
    assert [(r.start_ns, r.end_ns) for r in t.records] == [(7, 8), (8, 8)]
