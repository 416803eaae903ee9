"""The dataset room: MCAP sessions and ROS 2 bags in, time-sliced training shards out, loading for torch."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .config import SliceConfig
    from .errors import DatasetError
    from .loader import (
        IMAGENET_MEAN,
        IMAGENET_STD,
        Augment,
        ShardDataset,
        ShardLoader,
        decode_image,
        make_loader,
        normalize_batch,
        normalize_image,
        resize_square,
        rotate_twist,
    )
    from .shard import Shard
    from .slicer import FORMAT_VERSION, MAX_TWIST_AGE_NS, ShardSummary, slice_sessions, twist_in_force

__all__ = [
    "Augment",
    "DatasetError",
    "FORMAT_VERSION",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "MAX_TWIST_AGE_NS",
    "Shard",
    "ShardDataset",
    "ShardLoader",
    "ShardSummary",
    "SliceConfig",
    "decode_image",
    "make_loader",
    "normalize_batch",
    "normalize_image",
    "resize_square",
    "rotate_twist",
    "slice_sessions",
    "twist_in_force",
]

__getattr__, __dir__ = exports(__name__, __file__)
