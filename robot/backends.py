"""Opening a robot backend by name: the sim (default) or a UR arm with its wrist camera (and the robot TOML's
other cameras and TCP wrench).

`demotape deploy|teleop --robot ur --robot-config FILE.toml --camera /dev/video0` (or
`--camera wrist=/dev/video0,scene=/dev/video2`) come through here.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Literal

from .config import BACKENDS
from .errors import RobotError
from .hardware.cameras import CameraRig, open_camera
from .hardware.ur import RtdeLink, UrRobot
from .hardware.ur_config import load_ur_config
from .protocol import Robot
from .sim.robot import SimConfig, SimRobot


def open_robot(
    kind: Literal["sim", "ur"] | str = "sim",
    robot_config: str | Path | None = None,
    camera: str | None = None,
    *,
    sim: SimConfig | None = None,
    link: RtdeLink | None = None,
) -> Robot:
    """Opens a backend; close it with `close()`.

    Args:
        kind: "sim" (MuJoCo; the session clock starts now) or "ur" (ur_rtde and an OpenCV camera).
        robot_config: the robot TOML (required for "ur"; see robot/hardware/ur5e_example.toml).
        camera: the cameras' sources ("ur" only): a /dev/video device or a video file replaces the wrist
            camera's `camera.source`; `wrist=/dev/video0,scene=/dev/video2` names each camera's (every name
            other than `wrist` a `[cameras.NAME]` table of the TOML).
        sim: the sim's settings ("sim" only; None: the defaults).
        link: already open controller interfaces ("ur" only; None connects with ur_rtde).

    Raises:
        RobotError: an unknown kind, a missing or bad robot TOML, an unreachable controller, a camera that does
            not open (named), or a `[wrench]` the controller cannot give.
    """
    if kind == "sim":
        if robot_config is not None or camera is not None:
            raise RobotError("--robot-config and --camera are for --robot ur; the sim renders its own camera")
        return SimRobot(sim, start_ns=time.time_ns())
    if kind == "ur":
        if robot_config is None:
            raise RobotError("--robot ur needs --robot-config FILE.toml (a template: robot/hardware/ur5e_example.toml)")
        config = load_ur_config(robot_config, camera_source=camera)
        wrist = open_camera("wrist", config.camera)
        try:
            rig = CameraRig(config.cameras)
        except BaseException:
            wrist.close()
            raise
        return UrRobot(config, wrist, link=link, rig=rig)
    raise RobotError(f"unknown robot backend {kind!r}; available: {', '.join(BACKENDS)}")


def workspace_path(
    kind: str, robot_config: str | Path | None = None, override: str | Path | None = None, camera: str | None = None
) -> Path | None:
    """The safety workspace file a session on `kind` uses.

    The sim: `override` (None: the cup scene's default). A real arm: `override` (--workspace), else the robot
    TOML's `robot.workspace`; never the sim's default, which knows nothing of a real cell. `camera` stands in
    for a robot TOML without camera.source, as in `open_robot`.

    Raises:
        RobotError: a real arm with neither.
    """
    if override is not None or kind == "sim":
        return None if override is None else Path(override)
    found = load_ur_config(robot_config, camera).workspace if robot_config is not None else None
    if found is None:
        raise RobotError(
            "a real arm needs its cell's safety workspace: pass --workspace FILE.toml or set robot.workspace in "
            "the robot TOML (docs/hardware.md, 'Choosing the safety workspace')"
        )
    return found
