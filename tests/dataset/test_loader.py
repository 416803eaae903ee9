"""Loading a shard for training: decode, resize, ImageNet normalisation, twist stats, workers, augmentation."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from demotape.dataset import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    Augment,
    DatasetError,
    ShardDataset,
    SliceConfig,
    make_loader,
    slice_sessions,
)
from demotape.recorder import RecordResult


@pytest.fixture(scope="module")
def shard(session: RecordResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("shards")
    (summary,) = slice_sessions(SliceConfig((session.path,), out, (0.6,), val_fraction=0.5, fps=10.0))
    return summary.path


def test_items_are_uint8_rgb_and_batches_are_imagenet_normalised(shard: Path) -> None:
    ds = ShardDataset(shard, "all", image_size=64)
    image, target = ds[0]
    assert image.shape == (3, 64, 64) and image.dtype == torch.uint8
    bgr = cv2.imdecode(np.frombuffer(ds.jpeg(0), np.uint8), cv2.IMREAD_COLOR)
    rgb = cv2.cvtColor(cv2.resize(bgr, (64, 64), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(image.numpy().transpose(1, 2, 0), rgb)
    np.testing.assert_allclose(target.numpy() * ds.twist_std + ds.twist_mean, ds.twists[0], atol=1e-6)
    images, _ = next(iter(make_loader(ds, batch_size=4, shuffle=False, workers=0)))
    assert images.dtype == torch.float32 and images.shape == (4, 3, 64, 64)
    np.testing.assert_allclose(
        images[0].numpy().transpose(1, 2, 0), (rgb / 255.0 - IMAGENET_MEAN) / IMAGENET_STD, atol=1e-5
    )


@pytest.mark.parametrize("backend", ["process", "thread"])
def test_both_backends_yield_the_same_batches_unshuffled(shard: Path, backend: str) -> None:
    ds = ShardDataset(shard, "all", image_size=32)
    reference = [(x.clone(), y.clone()) for x, y in make_loader(ds, batch_size=8, shuffle=False, workers=0)]
    other = list(make_loader(ds, batch_size=8, shuffle=False, workers=2, backend=backend))  # type: ignore[arg-type]
    assert len(other) == len(reference)
    for (xa, ya), (xb, yb) in zip(reference, other, strict=True):
        assert torch.equal(xa, xb) and torch.equal(ya, yb)
    raw, _ = next(iter(make_loader(ds, batch_size=8, shuffle=False, workers=2, backend=backend, normalize=False)))  # type: ignore[arg-type]
    assert raw.dtype == torch.uint8


def test_splits_partition_the_shard(shard: Path) -> None:
    train, val, both = (ShardDataset(shard, s, image_size=32) for s in ("train", "val", "all"))
    assert len(train) > 0 and len(val) > 0 and len(train) + len(val) == len(both)
    normalised = (train.twists - train.twist_mean) / train.twist_std
    np.testing.assert_allclose(normalised.mean(axis=0), 0.0, atol=1e-4)


def test_loader_with_two_workers_yields_every_item(shard: Path) -> None:
    ds = ShardDataset(shard, "all", image_size=32)
    loader = make_loader(ds, batch_size=16, workers=2, shuffle=True, seed=3)
    assert len(loader) == -(-len(ds) // 16)
    targets = torch.cat([y for _, y in loader])
    assert len(targets) == len(ds)
    assert sorted(targets[:, 0].tolist()) == pytest.approx(sorted(ds[i][1][0].item() for i in range(len(ds))))


def test_augmentation_is_photometric_only(shard: Path) -> None:
    plain = ShardDataset(shard, "all", image_size=64)
    aug = ShardDataset(shard, "all", image_size=64, augment=Augment(noise=0.0), seed=1)
    a, b = plain[0][0].numpy().astype(float), aug[0][0].numpy().astype(float)
    assert not np.allclose(a, b)
    # Colour changes keep the picture in place: the spatial pattern correlates almost perfectly.
    assert np.corrcoef(a.mean(axis=0).ravel(), b.mean(axis=0).ravel())[0, 1] > 0.95
    assert torch.equal(plain[0][1], aug[0][1])


def test_bad_arguments_are_clear(shard: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="split"):
        ShardDataset(shard, "test")  # type: ignore[arg-type]
    with pytest.raises(DatasetError, match="image_size"):
        ShardDataset(shard, image_size=4)
    with pytest.raises(DatasetError, match="not a shard"):
        ShardDataset(tmp_path)
