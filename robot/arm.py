"""The arm's constants: a UR5e's Denavit-Hartenberg table, joint names in UR order, joint ranges and home.

The sim builds its bodies from them (sim/_mjcf.py), the kinematics chain follows them, the UR backend names its
joint states with them and the player reads joint states in their order: one place for every room.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class DHRow(NamedTuple):
    """One standard DH row: a [m], d [m], alpha [rad]."""

    a: float
    d: float
    alpha: float


# Universal Robots' UR5e DH parameters.
UR5E_DH: tuple[DHRow, ...] = (
    DHRow(0.0, 0.1625, math.pi / 2),
    DHRow(-0.425, 0.0, 0.0),
    DHRow(-0.3922, 0.0, 0.0),
    DHRow(0.0, 0.1333, math.pi / 2),
    DHRow(0.0, 0.0997, -math.pi / 2),
    DHRow(0.0, 0.0996, 0.0),
)

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

# UR5e joint ranges [rad]; the elbow is mechanically limited to +-pi.
JOINT_LIMITS: tuple[tuple[float, float], ...] = (
    (-2 * math.pi, 2 * math.pi),
    (-2 * math.pi, 2 * math.pi),
    (-math.pi, math.pi),
    (-2 * math.pi, 2 * math.pi),
    (-2 * math.pi, 2 * math.pi),
    (-2 * math.pi, 2 * math.pi),
)

# The UR "home" with the camera looking straight down about 0.49 m above the table.
HOME_JOINTS: tuple[float, ...] = (math.pi, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
