"""The recorder room's base error."""

from __future__ import annotations

from demotape.errors import DemotapeError


class RecorderError(DemotapeError):
    """Raised for a recording that cannot be written, read or recovered."""
