"""The dataset room: MCAP sessions and ROS 2 bags in, time-sliced training shards out (issue #3)."""

from __future__ import annotations

__all__: list[str] = []
