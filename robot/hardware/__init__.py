"""The hardware wing: a real UR arm over RTDE, its robot TOML, OpenCV cameras (the wrist camera and others) and
the UR's TCP wrench as the wrist force/torque sensor."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .camera import CameraConfig, Frame, OpenCVCamera
    from .cameras import CameraRig, MountedCamera, parse_camera_sources
    from .ur import RtdeLink, UrRobot, connect_rtde
    from .ur_config import UrConfig, load_ur_config
    from .wrench import UrWrenchSpec, WrenchConfig, WrenchSampler, tool_wrench

__all__ = [
    "CameraConfig",
    "CameraRig",
    "Frame",
    "MountedCamera",
    "OpenCVCamera",
    "RtdeLink",
    "UrConfig",
    "UrRobot",
    "UrWrenchSpec",
    "WrenchConfig",
    "WrenchSampler",
    "connect_rtde",
    "load_ur_config",
    "parse_camera_sources",
    "tool_wrench",
]

__getattr__, __dir__ = exports(__name__, __file__)
