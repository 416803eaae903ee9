"""The LeRobot wing: LeRobotDataset v3.0 in (a slice input, `describe_lerobot` for `demotape info`) and out
(`export_lerobot`, a shard as a LeRobot dataset), the layout's names in one place (`_spec.py`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from ._read import describe_lerobot
    from ._sensors import camera_key, vector_names
    from .export import LeRobotExportReport, export_lerobot

__all__ = [
    "LeRobotExportReport",
    "camera_key",
    "describe_lerobot",
    "export_lerobot",
    "vector_names",
]

__getattr__, __dir__ = exports(__name__, __file__)
