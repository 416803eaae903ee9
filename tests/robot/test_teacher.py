"""The scripted teacher: reaches the goal from varied starts, pauses 5-20 s between demos, is seeded."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from demotape.robot import (
    GoalSpec,
    Observation,
    Pose,
    RobotError,
    ScriptedTeacher,
    SimConfig,
    SimRobot,
    TeacherConfig,
    Twist,
    at_goal,
    goal_error,
    load_task,
    load_workspace,
)
from demotape.robot.geometry import draw_offset, quat_xyzw_from_matrix, rotvec_to_matrix
from demotape.robot.task.load import Task, builtin_text


def _run(seed: int, seconds: float, config: TeacherConfig | None = None) -> tuple[ScriptedTeacher, list[tuple]]:
    """Runs the teleop loop without rendering; returns the teacher and (t, recording, pose, cup) per tick."""
    sim = SimRobot(SimConfig(camera_width=32, camera_height=32))
    ws = load_workspace()
    teacher = ScriptedTeacher(sim, ws, GoalSpec(), config, seed=seed)
    log = []
    for _ in range(round(seconds * sim.rate_hz)):
        pose, cup = sim.ee_pose(), sim.target_position().copy()  # as captured, before the teacher acts
        action = teacher.act(Observation(sim.now_ns(), np.zeros((1, 1, 3), np.uint8), pose, sim.joint_state()))
        log.append((sim.now_ns(), action.recording, pose, cup, action.twist))
        sim.command(action.twist + ws.safety_twist(pose))
    sim.close()
    return teacher, log


def _demos(log: list[tuple]) -> list[tuple[int, int]]:
    rec = np.array([r for _, r, *_ in log], dtype=int)
    edges = np.diff(np.r_[0, rec, 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_teacher_reaches_the_goal_from_varied_starts(seed: int) -> None:
    teacher, log = _run(seed, 180.0)
    demos = _demos(log)
    assert len(demos) >= 5
    starts = [log[a][2].position for a, _ in demos]
    assert np.ptp(np.array(starts), axis=0).max() > 0.1  # the starts really vary
    finished = demos[:-1]  # the last demo may be cut by the end of the session
    assert teacher.demos_succeeded >= len(finished)
    for a, b in finished:
        _, _, pose, cup, _ = log[b - 1]
        assert at_goal(pose, cup, GoalSpec()), goal_error(pose, cup)
        _, _, start, cup0, _ = log[a]
        assert not at_goal(start, cup0, GoalSpec())


def test_repositioning_takes_five_to_twenty_seconds_with_the_button_off() -> None:
    _, log = _run(3, 240.0)
    demos = _demos(log)
    gaps = [(demos[i + 1][0] - demos[i][1]) / 30.0 for i in range(len(demos) - 1)]
    assert gaps and all(5.0 - 0.05 <= g <= 20.0 + 0.05 for g in gaps), gaps


def test_the_cup_moves_only_while_paused() -> None:
    _, log = _run(4, 240.0)
    for (_, rec0, _, cup0, _), (_, rec1, _, cup1, _) in pairwise(log):
        if not np.allclose(cup0, cup1):
            assert not rec0 and not rec1
    assert len({tuple(np.round(c, 4)) for *_, c, _ in log}) > 1


def test_a_move_probability_of_one_moves_the_cup_between_every_two_demos() -> None:
    # The spec's start.move_probability takes [0, 1]; 1 once failed at record time after the spec had passed.
    _, log = _run(4, 240.0, TeacherConfig(move_target_probability=1.0))
    demos = _demos(log)
    cups = [log[a][3] for a, _ in demos]
    assert len(cups) >= 4
    assert all(not np.allclose(c0, c1) for c0, c1 in pairwise(cups))
    with pytest.raises(RobotError, match=r"move_target_probability must be in \[0, 1\], got 1.5"):
        TeacherConfig(move_target_probability=1.5)


def test_same_seed_same_session_other_seed_other_session() -> None:
    _, a = _run(7, 30.0)
    _, b = _run(7, 30.0)
    _, c = _run(8, 30.0)
    twists = lambda log: np.array([t for *_, t in log])  # noqa: E731
    np.testing.assert_array_equal(twists(a), twists(b))
    assert not np.array_equal(twists(a), twists(c))


def test_joystick_respects_deadzone_and_full_stick_speed() -> None:
    config = TeacherConfig()
    _, log = _run(5, 120.0, config)
    demo_twists = np.array([t for _, rec, _, _, t in log if rec])
    assert np.abs(demo_twists[:, :3]).max() <= config.max_linear + 1e-12
    assert np.abs(demo_twists[:, 3:]).max() <= config.max_angular + 1e-12
    # Released sticks read exactly zero: the deadzone at work.
    assert (demo_twists == 0).mean() > 0.05


def test_goal_test_tolerances() -> None:
    spec = GoalSpec()
    cup = np.array([0.45, 0.0, 0.0])
    above = spec.aim(cup)
    down_rot = rotvec_to_matrix(np.array([np.pi, 0.0, 0.0]))  # camera axis (z) onto world -z
    down = quat_xyzw_from_matrix(down_rot)
    assert at_goal(Pose(*above, *down), cup, spec)
    assert not at_goal(Pose(above[0] + 0.03, above[1], above[2], *down), cup, spec)
    assert not at_goal(Pose(above[0], above[1], above[2] + 0.2, *down), cup, spec)
    tilted = quat_xyzw_from_matrix(rotvec_to_matrix(np.array([0.0, np.radians(15.0), 0.0])) @ down_rot)
    assert not at_goal(Pose(*above, *tilted), cup, spec)
    assert goal_error(Pose(*above, *tilted), cup).tilt_deg == pytest.approx(15.0, abs=1e-6)


def test_delay_and_lag_make_the_teacher_overshoot_sometimes() -> None:
    _, log = _run(2, 300.0)
    spec = GoalSpec()
    overshoots = []
    for a, b in _demos(log)[:-1]:
        err = np.array([spec.aim(cup) - pose.position for _, _, pose, cup, _ in log[a:b]])
        past = [(-np.sign(err[0, k]) * err[:, k]).max() for k in range(3) if abs(err[0, k]) > 0.02]
        overshoots.append(max(past, default=0.0))
    share = np.mean(np.array(overshoots) > 0.005)
    assert 0.05 < share < 0.8, overshoots


def test_dart_push_acts_only_in_demos_and_stays_out_of_the_label() -> None:
    sim = SimRobot(SimConfig(camera_width=32, camera_height=32))
    ws = load_workspace()
    plain = ScriptedTeacher(sim, ws, GoalSpec(), TeacherConfig(), seed=3)
    assert all(plain.act(_observe(sim)).disturbance == Twist() for _ in range(600))  # off by default
    sim.close()
    sim = SimRobot(SimConfig(camera_width=32, camera_height=32))
    teacher = ScriptedTeacher(sim, ws, GoalSpec(), TeacherConfig(perturb=0.3), seed=3)
    pushes, idle = [], []
    for _ in range(round(60 * sim.rate_hz)):
        action = teacher.act(_observe(sim))
        (pushes if action.recording else idle).append(action.disturbance.as_array())
        sim.command(action.twist + action.disturbance + ws.safety_twist(sim.ee_pose()))
    sim.close()
    assert not np.any(idle)  # repositioning is clean
    pushes_arr = np.array(pushes)
    scale = np.array([0.05] * 3 + [0.25] * 3)  # full stick
    std = (pushes_arr / scale).std(axis=0)
    assert np.all((std > 0.15) & (std < 0.45)), std  # about `perturb` of full stick
    # Slowly varying (0.6 s correlation), not white: neighbouring ticks are nearly the same push.
    lag1 = np.corrcoef(pushes_arr[:-1, 0], pushes_arr[1:, 0])[0, 1]
    assert lag1 > 0.9
    assert teacher.demos_succeeded >= 1  # and the teacher still gets there, correcting the drift
    with pytest.raises(RobotError, match="perturb"):
        TeacherConfig(perturb=-0.1)


def _observe(sim: SimRobot) -> Observation:
    return Observation(sim.now_ns(), np.zeros((1, 1, 3), np.uint8), sim.ee_pose(), sim.joint_state())


def test_starts_spread_by_area_reach_the_ring_s_outer_edge_as_often_as_its_area_says() -> None:
    """Drawn evenly over the distance, starts crowd the line of sight; by area the outer edge gets its share
    of the ring (the shelf's [0.03, 0.16] m: 31% of starts beyond 0.12 m by distance, 45% by area)."""
    rng = np.random.default_rng(0)
    span = (0.03, 0.16)
    for by_area, share in ((False, 0.04 / 0.13), (True, (0.16**2 - 0.12**2) / (0.16**2 - 0.03**2))):
        r = np.array([draw_offset(rng, span, by_area) for _ in range(20000)])
        assert span[0] <= r.min() and r.max() <= span[1]
        assert abs(np.mean(r > 0.12) - share) < 0.015


def test_a_task_s_lateral_spread_reaches_the_teacher(tmp_path: Path) -> None:
    """`start.lateral_spread = "area"` in a spec turns the teacher's draw by area on; the default leaves it off."""
    spec = builtin_text("shelf").replace("[start]\n", '[start]\nlateral_spread = "area"\n')
    (tmp_path / "shelf-area.toml").write_text(spec)
    area = load_task(str(tmp_path / "shelf-area.toml"))
    assert area.start.lateral_spread == "area" and area.teacher_config().start_offset_by_area
    assert area.to_dict()["start"]["lateral_spread"] == "area"
    assert not load_task("shelf").teacher_config().start_offset_by_area
    assert "lateral_spread" not in load_task("shelf").to_dict()["start"]  # the default keeps digests as they were


def _target_off_axis_deg(task: Task, n: int) -> np.ndarray:
    """How far off the camera's axis each of `n` demo starts puts the goal point [deg], drawn as
    `sample_demo_starts` draws them (seed 0: a target placement, then the start)."""
    out = []
    with SimRobot(SimConfig(camera_width=16, camera_height=16), task=task) as sim:
        teacher = ScriptedTeacher(sim, task.workspace(), task.goal, task.teacher_config(), seed=0, vary_scene=False)
        cfg = teacher.config
        for _ in range(n):
            sim.place_target((float(teacher._rng.uniform(*cfg.target_x)), float(teacher._rng.uniform(*cfg.target_y))))
            pos, rot = teacher._sample_start()
            look = teacher.aim() + task.goal.standoff_m * teacher.frame().view
            d = (look - pos) / np.linalg.norm(look - pos)
            out.append(np.degrees(np.arccos(np.clip(rot[:, 2] @ d, -1.0, 1.0))))
    return np.array(out)


def test_a_wider_start_tilt_jitter_puts_the_target_nearer_the_image_edge_and_keeps_it_in_view(
    tmp_path: Path,
) -> None:
    """`start.tilt_jitter_deg` spreads the start's tilt about the one that points the camera at the target: the
    cup's 5 degrees keep the target within 25 degrees of the axis, 12 take some starts past that (where the
    cup's default far-4 starts, 28.6), and none past the half field of view (30)."""
    spec = builtin_text("cup").replace("[start]\n", "[start]\ntilt_jitter_deg = 12.0\n")
    (tmp_path / "cup-jitter.toml").write_text(spec)
    wide, cup = load_task(str(tmp_path / "cup-jitter.toml")), load_task("cup")
    assert wide.teacher_config().start_tilt_jitter_deg == 12.0 and cup.teacher_config().start_tilt_jitter_deg == 5.0
    assert "tilt_jitter_deg" not in cup.to_dict()["start"]  # the default keeps digests as they were
    narrow_deg, wide_deg = _target_off_axis_deg(cup, 120), _target_off_axis_deg(wide, 120)
    assert narrow_deg.max() < 25.0
    assert (wide_deg > 25.0).sum() >= 3 and wide_deg.max() <= 30.0 + 0.5  # the camera sits 3 cm past the flange
    assert np.median(wide_deg) > np.median(narrow_deg) + 3.0


def test_a_demo_the_teacher_gives_up_on_is_discarded_and_the_arm_goes_home(tmp_path: Path) -> None:
    import json

    from mcap.reader import make_reader

    from demotape.recorder import RecordConfig, record_session
    from demotape.recorder.edits import load_edits
    from demotape.recorder.ros2 import deserialize

    # A teacher that gives up after half a second never reaches the goal: every demo is discarded.
    config = RecordConfig(
        out_dir=tmp_path, minutes=0.6, camera_size=32, seed=1, teacher=TeacherConfig(demo_timeout_s=0.5)
    )
    result = record_session(config)
    assert result.demos >= 2
    home = SimConfig().home_joints
    with open(result.path, "rb") as f:
        reader = make_reader(f)
        events = [
            (m.log_time, json.loads(deserialize(m.data, s.name).data))
            for s, _, m in reader.iter_messages(topics=["/events"])
        ]
        joints = [
            (m.log_time, deserialize(m.data, s.name))
            for s, _, m in reader.iter_messages(topics=["/robot/joint_states"])
        ]
        meta = next(r.metadata for r in reader.iter_metadata() if r.name == "demotape.session")
    kinds = [e["kind"] for _, e in events]
    assert kinds.count("teacher_rehome") >= result.demos - 1 and kinds.count("demo_discarded") >= result.demos - 1
    for t, e in events:
        if e["kind"] == "teacher_rehome":
            assert "never reached the goal" in e["message"]
            after = next(js for tj, js in joints if tj > t)  # the next tick's joints: at home, at rest
            np.testing.assert_allclose(after.position, home, atol=0.01)
    dropped = load_edits(result.path, meta["session_id"]).state().dropped
    assert len(dropped) == kinds.count("demo_discarded") >= result.demos - 1  # the slicer leaves them out


def test_a_joint_at_its_limit_sends_the_arm_home_between_demos_and_a_healthy_arm_stays() -> None:
    sim = SimRobot(SimConfig(camera_width=32, camera_height=32))
    teacher = ScriptedTeacher(sim, load_workspace(), GoalSpec(), seed=0)
    teacher._begin_reposition()
    assert teacher.rehomes == 0 and teacher.poll_events() == []
    wound = list(SimConfig().home_joints)
    wound[1] = -2 * np.pi + 0.01  # the shoulder wound up to its limit
    sim.set_joints(wound)
    teacher._begin_reposition()
    np.testing.assert_allclose(sim.joint_state().position, SimConfig().home_joints)
    (event,) = teacher.poll_events()
    assert event.kind == "teacher_rehome" and "shoulder_lift_joint at the joint limit" in event.message
