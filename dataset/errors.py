"""The dataset room's base error."""

from __future__ import annotations

from demotape.errors import DemotapeError


class DatasetError(DemotapeError):
    """Raised for inputs that cannot be sliced, shards that cannot be written or read."""
