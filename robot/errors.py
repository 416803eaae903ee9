"""The robot room's base error."""

from __future__ import annotations

from demotape.errors import DemotapeError


class RobotError(DemotapeError):
    """Raised for a bad robot, world, workspace or teacher configuration or state."""
