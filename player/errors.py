"""The player room's base error."""

from __future__ import annotations

from demotape.errors import DemotapeError


class PlayerError(DemotapeError):
    """Raised for a session that cannot be viewed or replayed, or an output that cannot be written."""
