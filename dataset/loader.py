"""Loading a shard for training: a torch Dataset and DataLoader.

Each item is (image, twist): the JPEG decoded with OpenCV, resized to the model input, RGB, normalised with
ImageNet mean/std as a float32 CxHxW tensor; the twist normalised by the shard's training-split stats.
Augmentation is photometric only (brightness, contrast, saturation, noise): flips or spatial warps would
change what the twist means.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from ._write import TWIST_COLUMNS
from .errors import DatasetError
from .shard import Shard

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)

Split = Literal["train", "val", "all"]


def _torch() -> Any:
    try:
        import torch
    except ImportError:
        raise DatasetError("loading shards for training needs torch: pip install torch==2.13.0") from None
    return torch


@dataclass(frozen=True)
class Augment:
    """Photometric augmentation strengths (0 disables each).

    Attributes:
        brightness: largest additive brightness change, fraction of full scale.
        contrast: largest relative contrast change.
        saturation: largest relative saturation change.
        noise: std of additive Gaussian pixel noise, fraction of full scale.
    """

    brightness: float = 0.15
    contrast: float = 0.15
    saturation: float = 0.15
    noise: float = 0.01


def decode_image(jpeg: bytes, size: int) -> npt.NDArray[np.uint8]:
    """JPEG bytes -> size x size x 3 uint8 RGB (area interpolation when shrinking)."""
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError("a shard image is not a decodable JPEG")
    if image.shape[0] != size or image.shape[1] != size:
        shrink = image.shape[0] > size
        image = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def normalize_image(rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
    """HxWx3 uint8 RGB -> 3xHxW float32, ImageNet-normalised."""
    x = (rgb.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def _augment(rgb: npt.NDArray[np.uint8], aug: Augment, rng: np.random.Generator) -> npt.NDArray[np.uint8]:
    x = rgb.astype(np.float32)
    if aug.saturation:
        grey = x.mean(axis=2, keepdims=True)
        x = grey + (x - grey) * (1.0 + rng.uniform(-aug.saturation, aug.saturation))
    if aug.contrast:
        x = (x - x.mean()) * (1.0 + rng.uniform(-aug.contrast, aug.contrast)) + x.mean()
    if aug.brightness:
        x += 255.0 * rng.uniform(-aug.brightness, aug.brightness)
    if aug.noise:
        x += rng.normal(0.0, 255.0 * aug.noise, x.shape).astype(np.float32)
    return np.clip(x, 0, 255).astype(np.uint8)


class ShardDataset:
    """A map-style torch Dataset over one split of a shard.

    Args:
        shard: the shard (or its directory).
        split: "train", "val" or "all".
        image_size: model input size [px] (square).
        augment: photometric augmentation, or None.
        seed: seeds augmentation (each worker and epoch draws its own stream from it).
    """

    def __init__(
        self,
        shard: Shard | str | Path,
        split: Split = "train",
        image_size: int = 224,
        augment: Augment | None = None,
        seed: int = 0,
    ) -> None:
        self.shard = shard if isinstance(shard, Shard) else Shard(shard)
        if split not in ("train", "val", "all"):
            raise DatasetError(f"split must be train, val or all, got {split!r}")
        if not 16 <= image_size <= 1024:
            raise DatasetError(f"image_size must be in [16, 1024] px, got {image_size}")
        table = self.shard.table(["image", "split", *TWIST_COLUMNS])
        if split != "all":
            mask = np.array(table.column("split").to_pylist()) == split
            table = table.filter(mask)
        self._images = table.column("image").combine_chunks()
        twists = np.stack([table.column(c).to_numpy() for c in TWIST_COLUMNS], axis=1).astype(np.float32)
        stats = self.shard.manifest["twist"]
        self.twist_mean = np.asarray(stats["mean"], dtype=np.float32)
        self.twist_std = np.asarray(stats["std"], dtype=np.float32)
        self.twists = twists  # physical units [m/s, rad/s]
        self._targets = (twists - self.twist_mean) / self.twist_std
        self.image_size = image_size
        self.augment = augment
        self.seed = seed
        self._rng: np.random.Generator | None = None

    def __len__(self) -> int:
        return len(self._targets)

    def jpeg(self, index: int) -> bytes:
        """The stored JPEG bytes of row `index`."""
        return bytes(self._images[index].as_py())

    def __getitem__(self, index: int) -> tuple[Any, Any]:
        torch = _torch()
        rgb = decode_image(self.jpeg(index), self.image_size)
        if self.augment is not None:
            if self._rng is None:
                info = torch.utils.data.get_worker_info()
                self._rng = np.random.default_rng(
                    [self.seed, info.id if info else 0, torch.initial_seed() % 2**32]
                )
            rgb = _augment(rgb, self.augment, self._rng)
        return torch.from_numpy(normalize_image(rgb)), torch.from_numpy(self._targets[index])


def make_loader(
    dataset: ShardDataset,
    batch_size: int = 32,
    shuffle: bool = True,
    workers: int = 2,
    seed: int = 0,
    drop_last: bool = False,
) -> Any:
    """A DataLoader over `dataset` with `workers` worker processes (0: in the main process), seeded."""
    torch = _torch()
    generator = torch.Generator()
    generator.manual_seed(seed)
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=shuffle,
        num_workers=workers,
        persistent_workers=workers > 0,
        generator=generator,
        drop_last=drop_last,
    )
