"""The dataset room's base error."""

from __future__ import annotations


class DatasetError(Exception):
    """Raised for inputs that cannot be sliced, shards that cannot be written or read."""
