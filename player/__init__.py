"""The player room: Rerun views, offline policy replay and closed-loop deployment (issues #5, #6)."""

from __future__ import annotations

__all__: list[str] = []
