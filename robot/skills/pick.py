"""Placeholder: the pick skill lands with #45 (robot/skills/__init__.py registers it)."""
