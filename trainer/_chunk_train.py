"""What `train` does differently for the chunk policy (`TrainConfig.policy = "chunk"`): which cameras and sensors
of the shard it reads (refusing what the shard lacks, naming what it has), its datasets, its architecture, and
what its checkpoint keeps besides a regressor's (the family, the cameras and the input statistics)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from demotape.dataset import ChunkDataset, DatasetError, Shard, shard_cameras, shard_has_wrench

from ._loss import shard_has_gripper
from .config import ALL_CAMERAS, WRIST_ONLY, ChunkModelConfig, TrainConfig
from .errors import TrainerError


class ChunkData(NamedTuple):
    """A chunk run's shard, read: the config after what the family turned off, both splits, the architecture."""

    config: TrainConfig
    adapted: dict[str, str]
    train: ChunkDataset
    val: ChunkDataset
    architecture: ChunkModelConfig


def _cameras(config: TrainConfig, shard: Shard) -> tuple[str, ...]:
    """The cameras a run reads: every one of the shard's for "all", else those asked, each checked."""
    have = shard_cameras(shard)
    if config.cameras == ALL_CAMERAS:
        return have
    missing = [c for c in config.cameras if c not in have]
    if missing:
        raise TrainerError(
            f"TrainConfig.cameras asks for {', '.join(missing)}, which {shard.name} does not have; it has: "
            f"{', '.join(have)}"
        )
    return tuple(config.cameras)


def _wrench_history(config: TrainConfig, shard: Shard) -> int:
    """The ticks of wrench a run reads: `wrench_history` where it reads the wrench, else 0."""
    has = shard_has_wrench(shard)
    if config.wrench_input and not has:
        raise TrainerError(
            f"TrainConfig.wrench_input: {shard.name} has no wrench columns (its sensors: "
            f"{_sensors(shard)}); train it with wrench_input=None or False"
        )
    return config.wrench_history if has and config.wrench_input is not False else 0


def _sensors(shard: Shard) -> str:
    sensors = shard.meta.sensors or {}
    parts = [f"cameras {', '.join(shard_cameras(shard))}"]
    parts += [name for name in ("wrench", "gripper") if sensors.get(name)]
    return ", ".join(parts)


def _wrist_only_off(config: TrainConfig, say: Callable[[str], None]) -> tuple[TrainConfig, dict[str, str]]:
    """The recipe's wrist-only views turned off (an asked one was refused by `TrainConfig`), and why."""
    adapted = {}
    on = [k for k in WRIST_ONLY if getattr(config, k)]
    for key in on:
        adapted[key] = "off: the chunk policy reads other cameras, the state and future actions, which do not follow it"
    if on:
        say(f"{', '.join(on)} off (the recipe's): the chunk policy's other inputs and future actions would not follow")
        config = replace(config, **dict.fromkeys(on, False))  # type: ignore[arg-type]  # switches, all bool
    return config, adapted


def chunk_data(config: TrainConfig, shard: Shard, scale: list[float], say: Callable[[str], None]) -> ChunkData:
    """Reads `shard` for a chunk run: its datasets (twists divided by `scale`) and the architecture.

    Raises:
        TrainerError: a camera or a wrench the shard lacks, or a shard `ChunkDataset` cannot read.
    """
    config, adapted = _wrist_only_off(config, say)
    cameras, history = _cameras(config, shard), _wrench_history(config, shard)
    augment = None
    if config.augment:
        from demotape.dataset import Augment

        augment = Augment()
    common: dict[str, Any] = dict(
        image_size=config.image_size,
        cameras=cameras,
        chunk=config.chunk,
        wrench_history=history,
        twist_std=scale,
        cache=config.cache_images,
    )
    try:
        train_ds = ChunkDataset(shard, "train", augment=augment, seed=config.seed, **common)
        val_ds = ChunkDataset(shard, "val", **common)
    except DatasetError as err:
        raise TrainerError(str(err)) from err
    architecture = ChunkModelConfig(
        cameras,
        chunk=config.chunk,
        state_dim=train_ds.states.shape[1] if config.state_input else 0,
        wrench_history=history,
        gripper=shard_has_gripper(shard),
        shared_trunk=config.shared_trunk,
        arch=config.arch,
        image_size=config.image_size,
        base_width=config.base_width,
        output_stride=config.output_stride,
        reduce_channels=config.reduce_channels,
        hidden=config.hidden,
    )
    wrench = f"{history} ticks of wrench" if history else "no wrench"
    say(
        f"chunk policy: cameras {', '.join(cameras)}, {'the state' if config.state_input else 'no state'}, {wrench}; "
        f"the next {config.chunk} actions{' with the gripper command' if architecture.gripper else ''}"
    )
    return ChunkData(config, adapted, train_ds, val_ds, architecture)


def chunk_record(data: ChunkDataset, architecture: ChunkModelConfig) -> dict[str, Any]:
    """What a chunk run's checkpoint keeps besides a regressor's: its family and its inputs' statistics (also in
    the state dict, as buffers; here for a reader without torch)."""

    def floats(values: np.ndarray) -> list[float]:
        return [float(v) for v in values]

    return {
        "policy": "chunk",
        "chunk_inputs": {
            "cameras": list(architecture.cameras),
            "state_names": list(data.state_names) if architecture.state_dim else [],
            "state_mean": floats(data.state_mean) if architecture.state_dim else [],
            "state_std": floats(data.state_std) if architecture.state_dim else [],
            "wrench_history": architecture.wrench_history,
            "wrench_mean": floats(data.wrench_mean) if architecture.wrench_history else [],
            "wrench_std": floats(data.wrench_std) if architecture.wrench_history else [],
            "actions": list(data.action_names),
        },
    }
