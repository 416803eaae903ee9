"""The safety workspace: zero inside, back inside outside, proportional to the distance, capped."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from demotape.robot import Cylinder, Plane, Pose, RobotError, Sphere, TiltLimit, Workspace, load_workspace
from demotape.robot.geometry import quat_xyzw_from_matrix, rotvec_to_matrix

coord = st.floats(-1.5, 1.5, allow_nan=False)
points = st.tuples(coord, coord, coord).map(np.array)
IDENTITY_DOWN = np.diag([1.0, -1.0, -1.0])  # camera axis straight down


def _pose(p: np.ndarray, rot: np.ndarray = IDENTITY_DOWN) -> Pose:
    return Pose(*map(float, p), *map(float, quat_xyzw_from_matrix(rot)))


SPHERE = Sphere((0.0, 0.0, 0.2), 0.5)
CYL = Cylinder((0.4, 0.0, 0.4), (0.0, 0.0, 1.0), 0.3, 0.3)
PLANE = Plane((0.0, 0.0, 0.1), (0.0, 0.0, 1.0))
WORKSPACES = [
    Workspace((SPHERE,), gain=2.0, max_linear=10.0),
    Workspace((CYL,), gain=1.5, max_linear=10.0),
    Workspace((PLANE,), gain=3.0, max_linear=10.0),
    Workspace((SPHERE, CYL, PLANE), gain=2.0, max_linear=10.0),
    Workspace((SPHERE, CYL), combine="union", gain=2.0, max_linear=10.0),
]


@pytest.mark.parametrize("ws", WORKSPACES, ids=["sphere", "cylinder", "plane", "intersection", "union"])
@settings(max_examples=150, deadline=None)
@given(p=points)
def test_zero_inside_and_points_back_inside_outside(ws: Workspace, p: np.ndarray) -> None:
    twist = ws.safety_twist(_pose(p))
    d = ws.distance(p)
    if d <= 0:
        assert twist.as_array() == pytest.approx(np.zeros(6))
        return
    v = IDENTITY_DOWN @ twist.linear  # back to the base frame
    assert np.linalg.norm(v) > 0
    # A small step along the safety velocity gets closer to (or into) the allowed region. At least 1 um: a
    # point on a boundary can be "outside" by rounding alone (5.6e-17 m, found by hypothesis on a fresh
    # machine), and a step of half that moves nothing in float64.
    step = p + v / np.linalg.norm(v) * min(1e-3, max(d / 2, 1e-6))
    assert ws.distance(step) < d


@pytest.mark.parametrize("vol", [SPHERE, CYL, PLANE], ids=["sphere", "cylinder", "plane"])
@settings(max_examples=150, deadline=None)
@given(p=points)
def test_magnitude_is_gain_times_distance_for_one_volume(vol: Sphere | Cylinder | Plane, p: np.ndarray) -> None:
    ws = Workspace((vol,), gain=2.5, max_linear=100.0)
    d = vol.sdf(p)
    speed = float(np.linalg.norm(ws.linear_correction(p)))
    assert speed == pytest.approx(2.5 * max(d, 0.0), abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(p=points)
def test_magnitude_is_capped(p: np.ndarray) -> None:
    ws = Workspace((SPHERE, CYL, PLANE), gain=5.0, max_linear=0.1)
    assert np.linalg.norm(ws.linear_correction(p)) <= 0.1 + 1e-12


@settings(max_examples=200, deadline=None)
@given(p=points)
def test_intersection_and_union_contain_as_documented(p: np.ndarray) -> None:
    inside = [v.sdf(p) <= 0 for v in (SPHERE, CYL)]
    assert Workspace((SPHERE, CYL)).contains(p) == all(inside)
    assert Workspace((SPHERE, CYL), combine="union").contains(p) == any(inside)


def test_twist_is_expressed_in_the_end_effector_frame() -> None:
    ws = Workspace((PLANE,), gain=1.0, max_linear=10.0)
    below = np.array([0.0, 0.0, 0.0])  # 10 cm below the allowed half-space
    # Camera looking down: its z is world -z, so "up" is -vz in the ee frame.
    assert ws.safety_twist(_pose(below)).vz == pytest.approx(-0.1)
    # Camera turned to look along world +x: world +z is its -x.
    look_x = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    assert ws.safety_twist(_pose(below, look_x)).vx == pytest.approx(-0.1)


def test_tilt_limit_turns_the_camera_back_towards_down() -> None:
    ws = Workspace((SPHERE,), tilt=TiltLimit(max_deg=30.0, gain=2.0, max_angular=5.0))
    inside = np.array([0.0, 0.0, 0.3])
    assert ws.safety_twist(_pose(inside)).as_array() == pytest.approx(np.zeros(6))
    tilted = rotvec_to_matrix(np.array([math.radians(50.0), 0.0, 0.0])) @ IDENTITY_DOWN
    twist = ws.safety_twist(_pose(inside, tilted))
    assert np.linalg.norm(twist.angular) == pytest.approx(2.0 * math.radians(20.0), rel=1e-6)
    # Turning along the safety angular velocity reduces the tilt.
    w_world = tilted @ twist.angular
    after = rotvec_to_matrix(w_world * 0.01) @ tilted
    assert -after[2, 2] > -tilted[2, 2]


def test_default_workspace_round_trips_through_its_dict() -> None:
    ws = load_workspace()
    assert Workspace.from_dict(ws.to_dict()) == ws
    assert ws.contains(np.array([0.45, 0.0, 0.35]))  # the goal above the default cup
    assert not ws.contains(np.array([0.45, 0.0, 0.05]))  # down at the table


def test_workspace_file_errors_are_clear(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "ws.toml"
    with pytest.raises(RobotError, match="not found"):
        load_workspace(path)
    path.write_text("combine = [")
    with pytest.raises(RobotError, match="not valid TOML"):
        load_workspace(path)
    path.write_text("[[sphere]]\ncenter = [0, 0]\nradius = 1\n")
    with pytest.raises(RobotError, match=r"sphere\[0\].center must be 3"):
        load_workspace(path)
    path.write_text("[[cube]]\nsize = 1\n")
    with pytest.raises(RobotError, match="unknown workspace keys"):
        load_workspace(path)
    path.write_text("[[sphere]]\ncenter = [0, 0, 0]\nradius = -1\n")
    with pytest.raises(RobotError, match="sizes must be > 0"):
        load_workspace(path)


def test_a_point_outside_a_cylinder_by_rounding_alone_is_pushed_back_through_its_side() -> None:
    """Hypothesis found it on a fresh machine: 5.6e-17 m outside the side wall, the push went along the axis."""
    ws = Workspace((CYL,), gain=1.5, max_linear=10.0)
    p = np.array([0.1, 0.0, 0.5])
    assert 0 < ws.distance(p) < 1e-12
    v = IDENTITY_DOWN @ ws.safety_twist(_pose(p)).linear
    assert v[0] > 0 and abs(v[2]) <= abs(v[0])
    assert ws.distance(p + v / np.linalg.norm(v) * 1e-6) < ws.distance(p)
