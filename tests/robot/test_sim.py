"""The simulated arm: UR5e kinematics, twist control through DLS IK, limits, rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from demotape.robot import HOME_JOINTS, RobotError, SimConfig, SimRobot, Twist


@pytest.fixture
def sim() -> SimRobot:
    with SimRobot(SimConfig(camera_width=64, camera_height=48)) as robot:
        yield robot


def test_zero_pose_matches_ur5e_forward_kinematics(sim: SimRobot) -> None:
    # UR5e tool0 at all-zero joints, from the DH table: (a2 + a3, -(d4 + d6), d1 - d5).
    sim.set_joints([0.0] * 6)
    np.testing.assert_allclose(sim.ee_position(), [-0.8172, -0.2329, 0.0628], atol=1e-4)


def test_home_pose_looks_straight_down(sim: SimRobot) -> None:
    sim.set_joints(HOME_JOINTS)
    np.testing.assert_allclose(sim.ee_rotation()[:, 2], [0.0, 0.0, -1.0], atol=1e-6)


def test_commanded_vz_moves_camera_along_its_own_axis(sim: SimRobot) -> None:
    axis = sim.ee_rotation()[:, 2].copy()
    start = sim.ee_position()
    for _ in range(30):
        sim.command(Twist(vz=0.05))
    moved = sim.ee_position() - start
    assert np.linalg.norm(moved) == pytest.approx(0.05, rel=0.03)
    assert np.dot(moved / np.linalg.norm(moved), axis) > 0.999
    np.testing.assert_allclose(sim.ee_rotation()[:, 2], axis, atol=1e-3)


def test_commanded_wz_spins_camera_in_place(sim: SimRobot) -> None:
    start_pos, start_rot = sim.ee_position(), sim.ee_rotation()
    for _ in range(30):
        sim.command(Twist(wz=0.5))
    np.testing.assert_allclose(sim.ee_position(), start_pos, atol=2e-3)
    np.testing.assert_allclose(sim.ee_rotation()[:, 2], start_rot[:, 2], atol=1e-3)
    turned = math.acos(np.clip(np.dot(sim.ee_rotation()[:, 0], start_rot[:, 0]), -1, 1))
    assert turned == pytest.approx(0.5, rel=0.03)


def test_linear_vx_moves_along_camera_x(sim: SimRobot) -> None:
    x_axis = sim.ee_rotation()[:, 0].copy()
    start = sim.ee_position()
    for _ in range(15):
        sim.command(Twist(vx=0.04))
    moved = sim.ee_position() - start
    assert np.dot(moved / np.linalg.norm(moved), x_axis) > 0.999


def test_speed_limits_clamp_the_applied_twist(sim: SimRobot) -> None:
    applied = sim.command(Twist(vx=5.0, wz=9.0))
    assert np.linalg.norm(applied.linear) == pytest.approx(sim.config.max_linear_speed)
    assert np.linalg.norm(applied.angular) == pytest.approx(sim.config.max_angular_speed)


component = st.one_of(
    st.floats(-50.0, 50.0, allow_nan=False),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 0.0, 1e300]),
)


@pytest.fixture(scope="module")
def tiny_sim() -> SimRobot:
    with SimRobot(SimConfig(camera_width=16, camera_height=16)) as robot:
        yield robot


@settings(max_examples=300, deadline=None)
@given(values=st.lists(component, min_size=6, max_size=6))
def test_any_command_is_clamped_to_the_speed_limits_and_keeps_its_direction(
    tiny_sim: SimRobot, values: list[float]
) -> None:
    wanted = Twist(*values)
    applied = tiny_sim.clamp_twist(wanted)
    if not all(math.isfinite(v) for v in values):
        assert applied == Twist()  # anything non-finite: zero twist, not a partial one
        return
    for got, asked, limit in (
        (applied.linear, wanted.linear, tiny_sim.config.max_linear_speed),
        (applied.angular, wanted.angular, tiny_sim.config.max_angular_speed),
    ):
        assert np.linalg.norm(got) <= limit * (1 + 1e-9)
        scale = np.abs(asked).max()
        if scale == 0:
            assert not got.any()
            continue
        unit = asked / scale / np.linalg.norm(asked / scale)  # no overflow for huge finite commands
        # atol: a subnormal component (1e-313) keeps only a few bits, so its relative error is large; 1e-15 m/s
        # (rad/s) is far below anything physical.
        want = unit * min(limit, scale * np.linalg.norm(asked / scale))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-15)


def test_joint_speed_limit_holds(sim: SimRobot) -> None:
    # Near a wrist singularity a small twist needs large joint speeds; they must be capped.
    sim.set_joints([math.pi, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.01, 0.0])
    for _ in range(10):
        sim.command(Twist(vy=0.25, wx=1.0))
        assert max(abs(v) for v in sim.joint_state().velocity) <= sim.config.max_joint_speed + 1e-9


def test_joint_position_limits_hold(sim: SimRobot) -> None:
    sim.set_joints([math.pi, -math.pi / 2, math.pi - 0.01, -math.pi / 2, -math.pi / 2, 0.0])
    for _ in range(60):
        sim.command(Twist(vx=-0.25))
    assert all(abs(q) <= math.pi + 1e-9 for q in sim.joint_state().position[2:3])


def test_non_finite_twist_is_applied_as_zero(sim: SimRobot) -> None:
    q = sim.joint_state().position
    applied = sim.command(Twist(vx=float("nan")))
    assert applied == Twist()
    assert sim.joint_state().position == q


def test_clock_advances_one_period_per_command() -> None:
    with SimRobot(SimConfig(camera_width=32, camera_height=32), start_ns=1_000) as robot:
        stamps = []
        for _ in range(90):
            stamps.append(robot.observe().stamp_ns)
            robot.command(Twist())
    assert stamps[0] == 1_000
    assert stamps[-1] - stamps[0] == round(89 * 1e9 / 30)
    assert set(np.diff(stamps)) <= {33_333_333, 33_333_334}


def test_render_sees_the_cup_from_above(sim: SimRobot) -> None:
    cup = sim.target_position()
    with SimRobot(SimConfig(camera_width=96, camera_height=96)) as robot:
        robot.place_target((robot.ee_position()[0], robot.ee_position()[1]))
        image = robot.render()
        assert image.shape == (96, 96, 3) and image.dtype == np.uint8
        centre = image[40:56, 40:56].astype(int)
        # The cup is red (its inside dark red); the table is beige.
        assert (centre[..., 0] > centre[..., 1] + 40).mean() > 0.9
        robot.place_target((cup[0] + 0.6, cup[1]))
        away = robot.render()[40:56, 40:56].astype(int)
        assert (away[..., 0] > away[..., 1] + 40).mean() < 0.1


def test_bad_config_names_the_field() -> None:
    with pytest.raises(RobotError, match="camera_width"):
        SimConfig(camera_width=2)
    with pytest.raises(RobotError, match="rate_hz"):
        SimConfig(rate_hz=0)
