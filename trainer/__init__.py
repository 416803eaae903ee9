"""The trainer room: the paper's ResNet twist regressor, fit on a shard, exported for deploy (issue #4)."""

from __future__ import annotations

__all__: list[str] = []
