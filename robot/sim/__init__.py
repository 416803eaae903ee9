"""The sim wing: the MuJoCo world standing in for the arm (twist control, eye-in-hand rendering), its MJCF,
the scene's look and the arm's kinematics on arrays."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .kinematics import arm_geoms, camera_offset_m, link_poses
    from .robot import SimConfig, SimRobot

__all__ = [
    "SimConfig",
    "SimRobot",
    "arm_geoms",
    "camera_offset_m",
    "link_poses",
]

__getattr__, __dir__ = exports(__name__, __file__)
