"""The trainer room's base error."""

from __future__ import annotations

from demotape.errors import DemotapeError


class TrainerError(DemotapeError):
    """Raised for a bad training config, an unusable checkpoint or a failed export."""
