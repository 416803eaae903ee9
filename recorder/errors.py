"""The recorder room's base error."""

from __future__ import annotations


class RecorderError(Exception):
    """Raised for a recording that cannot be written, read or recovered."""
