"""The cup task, as a spec, measures bit for bit what the original cup-only goal test measured.

`_original_*` are the pre-task code (robot/task/goal.py before task specs), kept here verbatim in substance: the
horizontal offset from the cup's axis, the flange height above its rim, the tilt from straight down.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from demotape.robot import Pose, at_goal, goal_error, load_task
from demotape.robot.geometry import matrix_from_quat_xyzw, quat_xyzw_from_matrix, rotvec_to_matrix

CUP_HEIGHT_M = 0.10  # the original scene's cup, rim above its base


def _original_error(pose: Pose, cup: np.ndarray) -> tuple[float, float, float]:
    p = pose.position
    axis = matrix_from_quat_xyzw(pose.quat_xyzw)[:, 2]
    tilt = math.degrees(math.acos(float(np.clip(-axis[2], -1.0, 1.0))))
    return float(np.hypot(p[0] - cup[0], p[1] - cup[1])), float(p[2] - cup[2] - CUP_HEIGHT_M), tilt


def _original_at_goal(pose: Pose, cup: np.ndarray) -> bool:
    offset, height, tilt = _original_error(pose, cup)
    return offset <= 0.025 and 0.15 <= height <= 0.35 and tilt <= 10.0


def _poses(rng: np.random.Generator, cup: np.ndarray, n: int) -> list[Pose]:
    down = np.diag([1.0, -1.0, -1.0])  # the camera looking straight down
    poses = []
    for _ in range(n):
        near = rng.random() < 0.5  # half near the goal, so both answers of at_goal are exercised
        spread = np.array([0.03, 0.03, 0.12]) if near else np.array([0.2, 0.2, 0.3])
        position = cup + np.array([0.0, 0.0, CUP_HEIGHT_M + 0.25]) + rng.normal(0.0, 1.0, 3) * spread
        turn = rotvec_to_matrix(rng.normal(0.0, math.radians(8.0 if near else 30.0), 3))
        poses.append(Pose(*position.tolist(), *quat_xyzw_from_matrix(turn @ down).tolist()))
    return poses


@pytest.mark.parametrize("cup_xy", [(0.45, 0.0), (0.52, -0.08), (0.38, 0.11)])
def test_the_cup_spec_measures_what_the_original_test_measured(cup_xy: tuple[float, float]) -> None:
    goal = load_task("cup").goal
    cup = np.array([cup_xy[0], cup_xy[1], 0.0])
    answers = set()
    for pose in _poses(np.random.default_rng(7), cup, 400):
        err = goal_error(pose, cup, goal)
        assert (err.offset_m, err.height_m, err.tilt_deg) == _original_error(pose, cup)  # exact, not close
        assert err.yaw_deg == 0.0
        assert at_goal(pose, cup, goal) == _original_at_goal(pose, cup)
        answers.add(at_goal(pose, cup, goal))
    assert answers == {True, False}


def test_the_teacher_aims_where_it_aimed() -> None:
    goal = load_task("cup").goal
    for x, y in [(0.45, 0.0), (0.5, 0.07), (0.41, -0.12)]:
        cup = np.array([x, y, 0.0])
        original = cup + np.array([0.0, 0.0, CUP_HEIGHT_M + 0.25])
        assert goal.aim(cup).tolist() == original.tolist()
