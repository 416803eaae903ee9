"""The trainer room's base error."""

from __future__ import annotations


class TrainerError(Exception):
    """Raised for a bad training config, an unusable checkpoint or a failed export."""
