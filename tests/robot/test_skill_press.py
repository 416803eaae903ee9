"""The press skill (robot/skills/press.py) on the built-in `press` task in its real dynamic sim: the scripted
teacher's joystick steers to the skill's setpoints, the record loop's safety twist and force limit apply, and
the one goal test (`StageTracker`) decides. The task is press.toml without its scene camera (rendering it
is most of a tick's time; it changes nothing the skill or the goal test reads), its scene varied as recorded."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from demotape.robot import ScriptedTeacher, SimConfig, SimRobot, load_task
from demotape.robot.skills.press import PressPhase, PressSkill, force_n, top_face
from demotape.robot.task._check import parse_task
from demotape.robot.task.load import Task, builtin_text
from demotape.robot.task.scene import Distractor, Scene
from demotape.robot.task.world import stage_met
from demotape.robot.teacher import Phase
from demotape.robot.types import Twist, Wrench

TEXT = builtin_text("press")
NO_SCENE_CAMERA = re.sub(
    r"\n# A camera fixed in the world.*?\n\[\[camera\]\].*?rate_hz = 30\.0[^\n]*\n", "\n", TEXT, flags=re.S
)


@dataclass
class Demo:
    """What one demo did: its stages' times [s] (None: not reached), the largest wrist force over every sample
    [N], the force limit's retreats, how often the skill lifted off to come over the button again, the forces
    read while the press stage's goal held [N] and the scenes shown."""

    times: list[float | None]
    done: bool
    peak_n: float = 0.0
    retreats: int = 0
    lifts: int = 0
    held_n: list[float] = field(default_factory=list)
    scenes: int = 0


def _task() -> Task:
    task = parse_task(NO_SCENE_CAMERA, "press-no-scene-camera.toml", None)
    assert task.cameras == () and task.stages == load_task("press").stages
    return task


def _demo(seed: int, on_tick: Callable[[SimRobot, PressSkill], None] | None = None, perturb: float = 0.0) -> Demo:
    """Runs the teacher from its first reposition (3 s) through its first demo, as the record loop does (with
    the study's DART push where `perturb` is given)."""
    task = _task()
    ws = task.workspace()
    assert ws.force is not None
    cfg = replace(task.teacher_config(), reposition_s=(3.0, 3.0), perturb=perturb)
    with SimRobot(SimConfig(camera_width=32, camera_height=32), task=task) as sim:
        teacher = ScriptedTeacher(sim, ws, task.goal, cfg, seed=seed)
        demo: Demo | None = None
        retreating, scenes = False, set()
        press = task.stages[0]
        ticks: list[tuple[int, bool, float]] = []  # each demo tick: its stamp, the press goal met, the force [N]
        for _ in range(60 * 30):
            obs = sim.observe()
            action = teacher.act(obs)
            retreat = ws.force.retreat(obs.wrench)
            safety = ws.safety_twist(obs.ee_pose)
            sim.command(safety + retreat if retreat is not None else action.twist + action.disturbance + safety)
            run = teacher._run
            if teacher.phase is Phase.REPOSITION and demo is not None:
                break  # the demo ended
            if teacher.phase is not Phase.DEMO or run is None:
                continue
            if demo is None:
                demo = Demo([], False)
            demo.retreats += retreat is not None and not retreating
            retreating = retreat is not None
            demo.peak_n = max([demo.peak_n, *(float(np.linalg.norm(s.wrench.force)) for s in obs.wrench)])
            scenes.add(id(teacher.scene))
            skill = run.skill
            world = sim.world_state()  # what the tracker read this tick (the sim has not stepped since)
            wrench = Wrench() if world.wrench is None else world.wrench
            ticks.append((obs.stamp_ns, stage_met(press, task, world), float(np.linalg.norm(wrench.force))))
            if isinstance(skill, PressSkill):
                demo.lifts = skill.lifts
                if on_tick is not None:
                    on_tick(sim, skill)
        assert demo is not None and run is not None
        records = run.tracker.records
        demo.times = [None if r.end_ns is None else (r.end_ns - r.start_ns) / 1e9 for r in records]
        demo.done, demo.scenes = run.tracker.done, len(scenes)
        for stamp, met, force in reversed(ticks):  # the press goal's last streak, up to the stage's end
            if records[0].end_ns is not None and stamp > records[0].end_ns:
                continue
            if not met:
                break
            demo.held_n.append(force)
    return demo


@pytest.mark.parametrize("seed", [0, 3])
def test_the_skill_presses_the_button_into_the_range_holds_it_and_lets_go(seed: int) -> None:
    demo = _demo(seed)
    assert demo.done, demo
    press, release = demo.times
    assert press is not None and press < 20.0 and release is not None and release < 5.0
    # the goal held for its 1 s (30 ticks at 30 Hz) with the force in [6, 14] N, and the limit never tripped
    assert len(demo.held_n) >= 29 and min(demo.held_n) >= 6.0 and max(demo.held_n) <= 14.0
    assert demo.retreats == 0 and demo.peak_n < 25.0 and demo.lifts == 0
    assert demo.scenes > 10  # the varied scene redrawn every half second of the demo


@pytest.mark.parametrize("seed", [0, 1])
def test_the_study_s_dart_push_slows_with_the_press_and_the_force_still_holds(seed: int) -> None:
    """`demotape experiment` records with perturb 0.3: of the teacher's full stick (5 cm/s, 0.25 rad/s) it
    pushed or levered the pressed tip past 14 N in every demo; of the press's own (4 mm/s) the goal holds."""
    demo = _demo(seed, perturb=0.3)
    assert demo.done, demo
    assert len(demo.held_n) >= 29 and min(demo.held_n) >= 6.0 and max(demo.held_n) <= 14.0
    assert demo.retreats == 0


def test_the_button_moved_from_under_the_tip_the_skill_lifts_comes_over_it_and_presses_again() -> None:
    moved: list[float] = []

    def move(sim: SimRobot, skill: PressSkill) -> None:
        w = sim.world_state().wrench
        if not moved and skill.phase is PressPhase.PRESS and w is not None and np.linalg.norm(w.force) > 4.0:
            x, y, _ = sim.object_pose("button")[0]
            sim.set_object("button", (float(x), float(y) + 0.07))  # a person slides it away mid-press
            moved.append(float(y))

    demo = _demo(1, move)
    assert moved and demo.lifts == 1 and demo.done, demo
    assert demo.retreats == 0 and demo.peak_n < 30.0


def test_the_skill_aims_at_the_button_s_cap_and_reads_the_mean_force_of_the_tick() -> None:
    task = load_task("press")
    (xy, top, radius) = top_face(task.objects[0])
    assert np.allclose(xy, 0.0) and top == pytest.approx(0.025) and radius == pytest.approx(0.025)
    assert force_n((Wrench(0, 0, -9), Wrench(0, 0, -11)), None) == pytest.approx(10.0)
    assert force_n((), Wrench(3, 4, 0)) == pytest.approx(5.0) and force_n((), None) == 0.0


def test_a_distractor_in_the_dynamic_world_is_seen_but_not_touched_so_press_has_none() -> None:
    """Scene variation's distractors are drawn, not simulated: the probe passes through one (press.toml says so
    and leaves them out)."""
    task = load_task("press")
    assert task.variation is not None and task.variation.distractors is None
    with SimRobot(SimConfig(camera_width=32, camera_height=32), task=_task(), scene_slots=1) as sim:
        tip_local = np.array([0.0, 0.05, 0.1])
        tip = sim.ee_position() + sim.ee_rotation() @ tip_local
        height = float(tip[2]) + 0.01  # its top 1 cm over the tip
        off = tip[:2] - sim.target_position()[:2]
        block = Distractor("box", (0.08, 0.08, height), (float(off[0]), float(off[1])), 0.0, (0.2, 0.8, 0.2))
        sim.apply_scene(Scene(distractors=(block,)))  # a block right under the tip
        for _ in range(30):
            sim.command(Twist(0.0, 0.0, 0.05))  # 5 cm/s along the flange's z (down), into the block
        world = sim.world_state()
        tip = sim.ee_position() + sim.ee_rotation() @ tip_local
        assert world.wrench is not None and tip[2] < height - 0.04  # 4 cm deep inside it
        assert world.touching == frozenset() and float(np.linalg.norm(world.wrench.force)) < 1.0
