"""Which way is down in the flange frame: from the pose's quaternion, and through the quarter turns and the
mirror as the image and the twist go through them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from demotape.dataset import ShardDataset, make_loader
from demotape.dataset._views import mirror_vectors, turn_vectors
from demotape.robot import down_in_flange as down_vectors
from demotape.robot.geometry import quat_xyzw_from_matrix, rotvec_to_matrix

GRAVITY = np.array([0.0, 0.0, -1.0])


def _rotations(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [rotvec_to_matrix(rng.normal(0.0, 1.5, 3)) for _ in range(n)]


def test_down_is_gravity_in_the_flange_frame() -> None:
    rotations = _rotations(20)
    quats = np.stack([quat_xyzw_from_matrix(r) for r in rotations])
    np.testing.assert_allclose(down_vectors(quats), [r.T @ GRAVITY for r in rotations], atol=1e-12)
    np.testing.assert_allclose(down_vectors([0.0, 0.0, 0.0, 2.0]), [GRAVITY], atol=1e-12)  # normalised first


def test_a_quarter_turn_reads_down_as_the_flange_yawed_by_it() -> None:
    """`rotate_twist`'s quarter turn is the flange yawed about its own z (checked against renders in
    test_loader.py); down must turn with it as any vector fixed in the world does."""
    for rotation in _rotations(10):
        for k in range(4):
            yawed = rotation @ rotvec_to_matrix(np.array([0.0, 0.0, k * np.pi / 2]))
            turned = turn_vectors(np.array([rotation.T @ GRAVITY]), np.array([k]))
            np.testing.assert_allclose(turned[0], yawed.T @ GRAVITY, atol=1e-12)


def test_the_mirror_reads_down_as_the_mirrored_world_does() -> None:
    """The mirrored world: reflected across the plane of the camera's x and z axes, the camera's y turned back."""
    for rotation in _rotations(10):
        normal = rotation[:, 1]
        reflect = np.eye(3) - 2.0 * np.outer(normal, normal)
        camera = reflect @ rotation @ np.diag([1.0, -1.0, 1.0])  # a proper rotation again
        assert np.isclose(np.linalg.det(camera), 1.0)
        mirrored = mirror_vectors(np.array([rotation.T @ GRAVITY]), np.array([True]))
        np.testing.assert_allclose(mirrored[0], camera.T @ (reflect @ GRAVITY), atol=1e-12)


def test_a_shard_with_downs_yields_them_turned_and_mirrored_with_the_images(shard: Path) -> None:
    """The session fixture's real flange poses; both loader backends, the views drawn once per batch."""
    ds = ShardDataset(shard, "all", image_size=32, rotate90=True, mirror=True, down=True, seed=5)
    ds.epoch = 1
    rows = np.arange(len(ds))
    table = ds.shard.table(["split", "pose_qx", "pose_qy", "pose_qz", "pose_qw"])
    raw = down_vectors(np.stack([table.column(c).to_numpy() for c in ("pose_qx", "pose_qy", "pose_qz", "pose_qw")], 1))
    np.testing.assert_allclose(np.linalg.norm(raw, axis=1), 1.0, atol=1e-6)
    views = ds.views(rows)
    (images, downs), targets = ds.__getitems__(list(rows))
    np.testing.assert_allclose(downs.numpy(), turn_vectors(mirror_vectors(raw, views.flips), views.turns), atol=1e-6)
    assert images.shape == (len(ds), 3, 32, 32) and targets.shape == (len(ds), 6)
    batches = {}
    for backend in ("process", "thread"):
        (images_b, downs_b), _ = next(
            iter(make_loader(ds, batch_size=len(ds), shuffle=False, workers=1, backend=backend))
        )  # type: ignore[arg-type]
        batches[backend] = (images_b, downs_b)
        assert images_b.dtype == torch.float32  # the images are normalised, the downs passed through
    assert torch.equal(batches["process"][1], batches["thread"][1]) and torch.equal(batches["thread"][1], downs)
    assert ShardDataset(shard, "all", image_size=32).downs is None  # off by default: a batch is (images, twists)
