"""The robot room's base error."""

from __future__ import annotations


class RobotError(Exception):
    """Raised for a bad robot, world, workspace or teacher configuration or state."""
