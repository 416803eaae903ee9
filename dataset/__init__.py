"""The dataset room: MCAP sessions, ROS 2 bags and LeRobot datasets in, time-sliced training shards out, loading for
torch, and shards out as LeRobot datasets."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from ._sensor_columns import GRIPPER_COLUMN
    from ._views import CHANNEL_ORDERS, Augment, mirror_twist, rotate_twist
    from .chunks import ChunkDataset, chunk_state, demo_chunks, shard_cameras, shard_has_wrench
    from .config import ExportConfig, SliceConfig
    from .errors import DatasetError
    from .lerobot._read import describe_lerobot
    from .lerobot.export import LeRobotExportReport, export_lerobot
    from .loader import (
        IMAGENET_MEAN,
        IMAGENET_STD,
        ShardDataset,
        ShardLoader,
        decode_image,
        make_loader,
        normalize_batch,
        normalize_image,
        resize_square,
    )
    from .shard import Shard, ShardFile, ShardManifest
    from .slicer import FORMAT_VERSION, MAX_TWIST_AGE_NS, ShardSummary, slice_sessions, twist_in_force
    from .task import session_task

__all__ = [
    "Augment",
    "CHANNEL_ORDERS",
    "ChunkDataset",
    "DatasetError",
    "ExportConfig",
    "FORMAT_VERSION",
    "GRIPPER_COLUMN",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "LeRobotExportReport",
    "MAX_TWIST_AGE_NS",
    "Shard",
    "ShardDataset",
    "ShardFile",
    "ShardLoader",
    "ShardManifest",
    "ShardSummary",
    "SliceConfig",
    "chunk_state",
    "decode_image",
    "demo_chunks",
    "describe_lerobot",
    "export_lerobot",
    "make_loader",
    "mirror_twist",
    "normalize_batch",
    "normalize_image",
    "resize_square",
    "rotate_twist",
    "session_task",
    "shard_cameras",
    "shard_has_wrench",
    "slice_sessions",
    "twist_in_force",
]

__getattr__, __dir__ = exports(__name__, __file__)
