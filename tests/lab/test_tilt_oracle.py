"""tools/tilt_oracle.py's controller: it turns the optical axis onto straight down, as the teacher's stick would."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np

from demotape.robot import TeacherConfig
from demotape.robot.geometry import rotvec_to_matrix

_spec = importlib.util.spec_from_file_location("tilt_oracle", Path(__file__).parents[2] / "tools" / "tilt_oracle.py")
assert _spec is not None and _spec.loader is not None
oracle = importlib.util.module_from_spec(_spec)
sys.modules["tilt_oracle"] = oracle
_spec.loader.exec_module(oracle)

DOWN_VIEW = np.diag([1.0, -1.0, -1.0])  # the flange's z (the optical axis) straight down


def test_no_command_when_looking_straight_down_whatever_the_yaw() -> None:
    for yaw in (0.0, 0.7, -2.0):
        rotation = DOWN_VIEW @ rotvec_to_matrix(np.array([0.0, 0.0, yaw]))
        np.testing.assert_allclose(oracle.tilt_command(rotation, TeacherConfig()), 0.0, atol=1e-12)


def test_a_small_tilt_is_turned_back_proportionally_and_a_large_one_at_full_stick() -> None:
    teacher = TeacherConfig()
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        small = oracle.tilt_command(DOWN_VIEW @ rotvec_to_matrix(0.02 * axis), teacher)
        np.testing.assert_allclose(small, -teacher.gain_angular * 0.02 * axis, atol=1e-9)
        large = oracle.tilt_command(DOWN_VIEW @ rotvec_to_matrix(0.5 * axis), teacher)
        np.testing.assert_allclose(large, -teacher.max_angular * axis, atol=1e-9)
