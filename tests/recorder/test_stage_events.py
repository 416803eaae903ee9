"""A staged task's stage changes on /events (recorder/stage_events.py): each demo's stages in order, exactly when
the goal test says, from a hand-made stream of world states and from a real recording of examples/tasks/stack.toml."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from demotape.recorder import RecordConfig, read_session, record_session
from demotape.recorder.stage_events import StageEvents
from demotape.robot import Command, JointState, Observation, Pose
from demotape.robot.task.load import load_task
from demotape.robot.task.stages import GraspGoal, Stage
from demotape.robot.task.world import ObjectPose, WorldState

ROOT = Path(__file__).resolve().parents[2]
STACK = ROOT / "examples" / "tasks" / "stack.toml"
RATE = 30.0
FLANGE = Pose(0.45, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0)


class _Button:
    """A source whose record button follows a script, one entry per tick."""

    def __init__(self, on: list[bool]) -> None:
        self.on, self.k = on, 0

    def act(self, obs: Observation) -> Command:
        self.k += 1
        return Command(recording=self.on[self.k - 1])


def _run(task_stages: tuple[Stage, ...], held_at: list[bool], on: list[bool]) -> list[tuple[int, str, str]]:
    """The events (tick, kind, message) of a grasp-only task over a stream where the cube is held and lifted
    at the ticks `held_at` says."""
    task = replace(load_task(STACK), stages=task_stages)
    k = {"tick": 0}

    def world() -> WorldState:
        held = held_at[k["tick"]]
        cube = ObjectPose((0.45, 0.0, 0.06 if held else 0.0), 0.0)
        return WorldState(
            {"cube": cube, "tray": ObjectPose((0.6, 0.1, 0.0), 0.0)}, FLANGE, held=frozenset({"cube"} if held else ())
        )

    events = StageEvents(_Button(on), task, world, RATE)
    out = []
    for tick in range(len(on)):
        k["tick"] = tick
        obs = Observation(round(tick * 1e9 / RATE), np.zeros((8, 8, 3), np.uint8), FLANGE, JointState((), (), ()))
        events.act(obs)
        out += [(tick, e.kind, e.message) for e in events.poll_events()]
    return out


GRASP = Stage("lift", GraspGoal("cube", lift_m=0.05, hold_s=0.1))  # 3 ticks at 30 Hz
AGAIN = Stage("again", GraspGoal("cube", lift_m=0.05, hold_s=0.1), time_limit_s=0.5)


def test_each_stage_starts_and_ends_when_its_goal_has_held_in_order() -> None:
    held = [False] * 5 + [True] * 10 + [False] * 5
    events = _run((GRASP, AGAIN), held, [True] * 20)
    # lift: held from tick 5, its third held tick (7) ends it; again is tested on the same snapshot and holds
    # ticks 7, 8, 9: done at 9
    assert events == [
        (0, "stage_start", "lift"),
        (7, "stage_done", "lift in 0.233 s"),
        (7, "stage_start", "again"),
        (9, "stage_done", "again in 0.067 s"),
    ]


def test_a_demo_that_ends_or_runs_out_of_time_says_where_it_stopped() -> None:
    never = [False] * 40
    ended = _run((GRASP,), never, [True] * 10 + [False] * 5 + [True] * 3)
    # the demo's end says where it stopped; the next demo starts over at the first stage
    assert ended == [(0, "stage_start", "lift"), (10, "stage_stopped", "lift"), (15, "stage_start", "lift")]
    # `again` fails 0.5 s after it started
    timed = _run((GRASP, AGAIN), [False] * 5 + [True] * 3 + [False] * 32, [True] * 40)
    assert timed[:3] == [(0, "stage_start", "lift"), (7, "stage_done", "lift in 0.233 s"), (7, "stage_start", "again")]
    assert timed[3:] == [(23, "stage_stopped", "again")]  # 16 ticks = 0.533 s > 0.5 s after tick 7


def test_a_recording_of_a_staged_task_records_its_stage_changes(tmp_path: Path) -> None:
    done = record_session(RecordConfig(out_dir=tmp_path, minutes=0.25, camera_size=32, task=str(STACK)))
    events = [json.loads(p) for p in read_session(done.path).topics["/events"].payloads]
    staged = [(e["kind"], e["message"].split(" in ")[0]) for e in events if e["kind"].startswith("stage_")]
    # the scripted teacher looks at the cube, grasps and lifts it, puts it on the tray: each stage done in order
    demo = [("stage_start", "above-cube"), ("stage_done", "above-cube"), ("stage_start", "lift")]
    demo += [("stage_done", "lift"), ("stage_start", "on-tray"), ("stage_done", "on-tray")]
    assert done.demos >= 1 and staged[:6] == demo
    times = [float(e["message"].split(" in ")[1].removesuffix(" s")) for e in events if e["kind"] == "stage_done"]
    assert all(0.0 < t < 40.0 for t in times)  # each within its stage's time limit
