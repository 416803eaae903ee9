"""The trainer tests' tiny TwistNet run: 64 px, a width-8 trunk, a 32-unit head, two epochs of 16 images."""

from __future__ import annotations

from pathlib import Path

from demotape.trainer import TrainConfig


def tiny_config(shard: Path, out: Path, **changes: object) -> TrainConfig:
    """A TrainConfig that trains in seconds on a test shard; `changes` are fields set besides."""
    base: dict[str, object] = dict(
        shard=shard,
        out_dir=out,
        epochs=2,
        batch_size=16,
        image_size=64,
        base_width=8,
        hidden=32,
        reduce_channels=8,
        lr=3e-3,
    )
    base.update(changes)
    return TrainConfig(**base)  # type: ignore[arg-type]
