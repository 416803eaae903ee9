"""`demotape devices`, and the options every command that drives an arm shares (`--robot`, `--workspace`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from demotape.robot.config import BACKENDS

from ._fields import Flag

# The flags of a command that runs on a robot: the backend, its TOML and camera (the fields of
# robot.config.RobotSelection; DeployConfig has the same three).
ROBOT_FLAGS = (
    Flag("robot", choices=BACKENDS),
    Flag("robot_config", metavar="FILE.toml"),
    Flag(
        "camera",
        metavar="SOURCE|NAME=SOURCE,...",
        help="for --robot ur: the wrist camera's source (/dev/video0 or a video file), or each camera's by name "
        "(wrist=/dev/video0,scene=/dev/video2; a name other than wrist needs its [cameras.NAME] in the robot TOML); "
        "default: the TOML's sources",
    ),
)
WORKSPACE = Flag("workspace", metavar="TOML")


def register(sub: Any) -> None:
    """Adds the robot room's commands."""
    p = sub.add_parser(
        "devices",
        help="list the gamepads and SpaceMice demotape can see",
        description="Lists attached gamepads (through SDL's GameController API) and 3Dconnexion SpaceMice "
        "(through HID), each with the name to pass as `teleop --device-name` or `deploy --takeover-device`.",
    )
    p.add_argument("--json", action="store_true", help="one JSON object instead of text")
    p.set_defaults(func=_devices)


def _found() -> dict[str, Any]:
    from demotape.robot import RobotError

    found: dict[str, Any] = {}
    for kind in ("gamepad", "spacemouse"):
        try:
            if kind == "gamepad":
                from demotape.robot.devices.gamepad import list_gamepads

                found[kind] = [{"name": n} for n in list_gamepads()]
            else:
                from demotape.robot.devices.spacemouse import list_spacemice

                found[kind] = [{"name": n, "path": p} for n, p in list_spacemice()]
        except RobotError as err:
            found[kind] = {"error": str(err)}
    return found


def _devices(args: argparse.Namespace) -> int:
    found = _found()
    if args.json:
        print(json.dumps(found, indent=2))
        return 0
    for kind, items in found.items():
        if isinstance(items, dict):
            print(f"{kind}: unavailable: {items['error']}")
        elif not items:
            print(f"{kind}: none attached")
        for item in items if isinstance(items, list) else []:
            extra = f"  ({item['path']})" if "path" in item else ""
            print(f"{kind}: {item['name']}{extra}    --device {kind} --device-name {json.dumps(item['name'])}")
    return 0
