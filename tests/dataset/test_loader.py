"""Loading a shard for training: decode, resize, ImageNet normalisation, twist stats, workers, augmentation."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from demotape.dataset import (
    CHANNEL_ORDERS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    Augment,
    DatasetError,
    ShardDataset,
    SliceConfig,
    make_loader,
    mirror_twist,
    rotate_twist,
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
@pytest.mark.parametrize("spatial", [False, True], ids=["plain", "turned-mirrored-and-shuffled"])
def test_both_backends_yield_the_same_batches_unshuffled(shard: Path, backend: str, spatial: bool) -> None:
    """Every backend applies what the dataset draws (the thread backend once left the mirror out, and then the
    channel shuffle: a study trained with it gave the very losses of one without)."""
    ds = ShardDataset(shard, "all", image_size=32, rotate90=spatial, mirror=spatial, channel_shuffle=spatial, seed=3)
    if spatial:
        ds.epoch = 1
        views = ds.views(np.arange(len(ds)))
        assert views.flips.any() and views.turns.any() and views.orders.any()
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


def test_a_quarter_turned_image_is_what_the_camera_sees_after_a_quarter_yaw(tmp_path: Path) -> None:
    """rotate_twist against the world: render a pose and the same pose yawed by k x 90 degrees about the optical
    axis; np.rot90(image, k) must be the second view, and rotate_twist must map the teacher's error there."""
    from demotape.robot import GoalSpec, SimConfig, SimRobot, load_workspace
    from demotape.robot.geometry import rotvec_to_matrix
    from demotape.robot.teacher import ScriptedTeacher

    goal = GoalSpec()
    with SimRobot(SimConfig(camera_width=64, camera_height=64)) as sim:
        teacher = ScriptedTeacher(sim, load_workspace(None))
        tilted = rotvec_to_matrix(np.radians([7.0, -9.0, 0.0])) @ sim.ee_rotation()
        target = goal.aim(sim.target_position()) + np.array([0.05, -0.03, 0.04])
        views, errors = [], []
        for k in range(4):
            sim.set_joints(sim.solve_ik(target, tilted @ rotvec_to_matrix(np.array([0.0, 0.0, k * np.pi / 2]))))
            views.append(sim.render().astype(np.int16))
            errors.append(teacher._pose_error_ee(goal.aim(sim.target_position()), None))
    for k in (1, 2, 3):
        diffs = [np.abs(np.rot90(views[0], j) - views[k]).mean() for j in range(4)]
        assert int(np.argmin(diffs)) == k and diffs[k] < 0.2 * min(d for j, d in enumerate(diffs) if j != k)
        np.testing.assert_allclose(rotate_twist(errors[0][None], np.array([k]))[0], errors[k], atol=3e-3)


def test_rotate90_turns_images_and_twists_together_seeded_per_epoch(shard: Path) -> None:
    plain = ShardDataset(shard, "all", image_size=32)
    turned = ShardDataset(shard, "all", image_size=32, rotate90=True, seed=3)
    rows = np.arange(len(plain))
    for epoch in (1, 2):
        turned.epoch = epoch
        ks = turned._quarter_turns(rows)
        images, targets = turned.__getitems__(list(rows))
        base, _ = plain.__getitems__(list(rows))
        for i in rows[:12]:
            np.testing.assert_array_equal(images[i].numpy(), np.rot90(base[i].numpy(), ks[i], axes=(1, 2)))
        physical = targets.numpy() * turned.twist_std + turned.twist_mean
        np.testing.assert_allclose(physical, rotate_twist(plain.twists, ks), atol=1e-5)
        assert set(ks.tolist()) == {0, 1, 2, 3}  # every turn occurs
        np.testing.assert_array_equal(ks, turned._quarter_turns(rows))  # same seed and epoch, same turns
    turned.epoch = 1
    assert not np.array_equal(ks, turned._quarter_turns(rows))  # another epoch, other turns


def _mirrored_views(task_name: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The task's camera image and teacher error from a tilted, turned pose and from that pose mirrored across
    the world's y = 0 (its camera y turned back), with the target at its default place on that plane."""
    from demotape.robot import SimConfig, SimRobot, load_task
    from demotape.robot.geometry import rotvec_to_matrix
    from demotape.robot.teacher import ScriptedTeacher, start_base

    task = load_task(task_name)
    goal = task.goal
    mirror = np.diag([1.0, -1.0, 1.0])
    images, errors = [], []
    with SimRobot(SimConfig(camera_width=64, camera_height=64), task=task) as sim:
        assert sim.target_yaw() == 0.0 and sim.target_position()[1] == 0.0  # the mirror plane is the world's y = 0
        teacher = ScriptedTeacher(sim, task.workspace(), goal)
        rot = rotvec_to_matrix(np.radians([7.0, -9.0, 20.0])) @ start_base(
            goal, goal.frame(sim.target_position(), 0.0), sim.ee_rotation()
        )
        pos = goal.aim(sim.target_position()) + np.array([0.04, -0.03, 0.04])
        for p, r in ((pos, rot), (mirror @ pos, mirror @ rot @ mirror)):
            sim.set_joints(sim.solve_ik(p, r))
            images.append(sim.render().astype(np.int16))
            errors.append(teacher._pose_error_ee(goal.aim(sim.target_position()), goal.rotation(teacher.frame())))
    return images, errors


def test_a_flipped_image_is_what_the_camera_sees_in_the_mirrored_world() -> None:
    """mirror_twist against the world: the mug (symmetric across its handle's plane, world y = 0 here) seen from
    a pose and from its mirror image. The flipped first view's mug must be where the second view's is, and
    mirror_twist must map the teacher's error there."""
    (a, b), errors = _mirrored_views("mug")
    first, second = ((im[..., 2] - im[..., 0] > 60) | (im[..., 0] + im[..., 1] - im[..., 2] > 250) for im in (a, b))

    def iou(a: np.ndarray, b: np.ndarray) -> float:
        return float((a & b).sum() / (a | b).sum())

    assert 40 < second.sum() < 0.5 * second.size  # the mug and its handle, not the table
    assert iou(first[::-1], second) > 0.9 > 0.5 > max(iou(first, second), iou(first[:, ::-1], second))
    assert abs(errors[0][5]) > 0.1  # the pose is turned off the handle's axis: a yaw to correct
    np.testing.assert_allclose(mirror_twist(errors[0][None], np.array([True]))[0], errors[1], atol=3e-3)


def test_a_flipped_image_of_a_yaw_free_goal_is_the_mirrored_world_too() -> None:
    """The shelf (`goal.mirror_axis`: crate and marker symmetric left to right, any yaw counts): the flipped view
    is the mirrored pose's view pixel for pixel (up to edge aliasing), and the teacher's error mirrors with it."""
    (a, b), errors = _mirrored_views("shelf")
    flipped, plain, sideways = (float(np.abs(x - b).mean()) for x in (a[::-1], a, a[:, ::-1]))
    assert flipped < 2.0 and min(plain, sideways) > 30.0  # grey levels, 0-255
    assert abs(errors[0][3]) > 0.1  # a tilt to correct, which the mirror turns the other way
    np.testing.assert_allclose(mirror_twist(errors[0][None], np.array([True]))[0], errors[1], atol=5e-3)


def test_mirror_flips_images_and_twists_together_seeded_per_epoch(shard: Path) -> None:
    plain = ShardDataset(shard, "all", image_size=32)
    both = ShardDataset(shard, "all", image_size=32, mirror=True, rotate90=True, seed=3)
    rows = np.arange(len(plain))
    base, _ = plain.__getitems__(list(rows))
    for epoch in (1, 2):
        both.epoch = epoch
        flips, ks = both._flips(rows), both._quarter_turns(rows)
        images, targets = both.__getitems__(list(rows))
        for i in rows[:12]:
            flipped = base[i].numpy()[:, ::-1] if flips[i] else base[i].numpy()  # CHW: rows are axis 1
            np.testing.assert_array_equal(images[i].numpy(), np.rot90(flipped, ks[i], axes=(1, 2)))
        physical = targets.numpy() * both.twist_std + both.twist_mean
        np.testing.assert_allclose(physical, rotate_twist(mirror_twist(plain.twists, flips), ks), atol=1e-5)
        assert 0.3 < flips.mean() < 0.7
        np.testing.assert_array_equal(flips, both._flips(rows))  # same seed and epoch, same flips
    both.epoch = 1
    assert not np.array_equal(flips, both._flips(rows))
    twist = np.array([[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]])
    np.testing.assert_array_equal(mirror_twist(twist, np.array([True])), [[0.1, -0.2, 0.3, -0.4, 0.5, -0.6]])
    np.testing.assert_array_equal(mirror_twist(twist, np.array([False])), twist)


def test_channel_shuffle_permutes_colours_only_seeded_per_epoch(shard: Path) -> None:
    plain = ShardDataset(shard, "all", image_size=32)
    shuffled = ShardDataset(shard, "all", image_size=32, channel_shuffle=True, mirror=True, seed=3)
    rows = np.arange(len(plain))
    base, base_targets = plain.__getitems__(list(rows))
    shuffled.epoch = 1
    orders, flips = shuffled._orders(rows), shuffled._flips(rows)
    images, targets = shuffled.__getitems__(list(rows))
    for i in rows:
        want = base[i].numpy()[CHANNEL_ORDERS[orders[i]]]  # CHW: channels are axis 0
        np.testing.assert_array_equal(images[i].numpy(), want[:, ::-1] if flips[i] else want)
    np.testing.assert_allclose(  # the colours change, the command does not (beyond the mirror's)
        targets.numpy() * shuffled.twist_std + shuffled.twist_mean, mirror_twist(plain.twists, flips), atol=1e-5
    )
    assert set(orders.tolist()) == set(range(6)) and CHANNEL_ORDERS[0] == [0, 1, 2]
    np.testing.assert_array_equal(orders, shuffled._orders(rows))
    shuffled.epoch = 2
    assert not np.array_equal(orders, shuffled._orders(rows))
    assert not plain._orders(rows).any() and torch.equal(plain.__getitems__(list(rows))[0], base)
    assert torch.equal(plain.__getitems__(list(rows))[1], base_targets)


def test_cached_images_equal_decoded_ones_and_augment_on_top(shard: Path) -> None:
    rows = list(range(8))
    fresh = ShardDataset(shard, "all", image_size=48, augment=Augment(), seed=1)
    cached = ShardDataset(shard, "all", image_size=48, augment=Augment(), seed=1, cache=True)
    for epoch in (0, 1):  # the first pass fills the cache, the second reads it
        fresh.epoch = cached.epoch = epoch
        np.testing.assert_array_equal(fresh.__getitems__(rows)[0].numpy(), cached.__getitems__(rows)[0].numpy())
    assert cached._cached[rows].all()


def test_twist_std_overrides_the_shards_scales(shard: Path) -> None:
    ds = ShardDataset(shard, "all", image_size=32, twist_std=[2.0] * 6)
    np.testing.assert_allclose(ds._targets, (ds.twists - ds.twist_mean) / 2.0, atol=1e-6)
