"""The hardware wing: a real UR arm over RTDE, its robot TOML, and an OpenCV wrist camera."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .camera import CameraConfig, Frame, OpenCVCamera
    from .ur import RtdeLink, UrRobot, connect_rtde
    from .ur_config import UrConfig, load_ur_config

__all__ = [
    "CameraConfig",
    "Frame",
    "OpenCVCamera",
    "RtdeLink",
    "UrConfig",
    "UrRobot",
    "connect_rtde",
    "load_ur_config",
]

__getattr__, __dir__ = exports(__name__, __file__)
