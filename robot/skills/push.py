"""Placeholder: the push skill lands with #45 (robot/skills/__init__.py registers it)."""
