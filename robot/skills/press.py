"""Placeholder: the press skill lands with #45 (robot/skills/__init__.py registers it)."""
