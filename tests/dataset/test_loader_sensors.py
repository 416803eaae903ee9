"""`ShardDataset` opted in to the other cameras and the state (a real sensor session's shard), and its default
items unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demotape.dataset import DatasetError, Shard, ShardDataset, SliceConfig, decode_image, make_loader, slice_sessions

from ._foreign import rewrite, sensor_session

STATE_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw", "fx", "fy", "fz", "tx", "ty", "tz", "gripper_opening")
STATE_COLUMNS = (
    [f"pose_{c}" for c in STATE_NAMES[:7]] + [f"wrench_{c}" for c in STATE_NAMES[7:13]] + ["gripper_opening"]
)


@pytest.fixture(scope="module")
def shard(tmp_path_factory: pytest.TempPathFactory) -> Shard:
    tmp = tmp_path_factory.mktemp("loader")
    path = rewrite(sensor_session(tmp_path_factory.getbasetemp()), tmp / "foreign.mcap")
    slice_sessions(SliceConfig((path,), tmp / "shards", (10.0,)), warn=lambda line: None)
    return Shard(tmp / "shards" / "cup-10")


def test_the_default_items_are_todays(shard: Shard) -> None:
    ds = ShardDataset(shard, split="all", image_size=32)
    image, twist = ds[3]
    assert tuple(image.shape) == (3, 32, 32) and tuple(twist.shape) == (6,)
    row = shard.table(["image"]).column("image")[3].as_py()
    assert np.array_equal(image.numpy(), decode_image(row, 32).transpose(2, 0, 1))
    assert ds.state_names == () and ds.states is None and len(ds.action_names) == 6


def test_cameras_and_state_give_every_image_the_state_and_the_gripper_action(shard: Shard) -> None:
    ds = ShardDataset(shard, split="all", image_size=32, cameras=("wrist", "scene"), state=True)
    assert ds.state_names == STATE_NAMES and ds.action_names == ("vx", "vy", "vz", "wx", "wy", "wz", "gripper")
    (images, states), actions = ds.__getitems__([0, 5])
    assert tuple(images.shape) == (2, 2, 3, 32, 32) and str(images.dtype) == "torch.uint8"
    assert tuple(states.shape) == (2, 14) and tuple(actions.shape) == (2, 7) and str(states.dtype) == "torch.float32"
    table = shard.table(["image", "image_scene", "split", "gripper", *STATE_COLUMNS])
    for k, row in enumerate((0, 5)):
        for cam, column in enumerate(("image", "image_scene")):
            expected = decode_image(table.column(column)[row].as_py(), 32).transpose(2, 0, 1)
            assert np.array_equal(images[k, cam].numpy(), expected)
        physical = [table.column(c)[row].as_py() for c in STATE_COLUMNS]
        assert states[k].numpy() * ds.state_std + ds.state_mean == pytest.approx(physical, abs=1e-4)
    train = np.array(table.column("split").to_pylist()) == "train"
    gripper = table.column("gripper").to_numpy()
    g = (gripper[[0, 5]] - gripper[train].mean()) / max(gripper[train].std(), 1e-6)
    assert actions[:, 6].numpy() == pytest.approx(g, abs=1e-4)
    assert actions[:, :6].numpy() == pytest.approx(ds.targets(np.array([0, 5]), np.zeros(2, np.int64))[:, :6])
    values = np.stack([table.column(c).to_numpy() for c in STATE_COLUMNS], axis=1)[train]
    assert ds.state_mean == pytest.approx(values.mean(axis=0), rel=1e-4, abs=1e-6)


@pytest.mark.parametrize("backend", ["thread", "process"])
def test_the_loader_batches_every_camera_and_the_state(shard: Shard, backend: str) -> None:
    ds = ShardDataset(shard, split="all", image_size=32, cameras=("scene", "wrist"), state=True, cache=True)
    loader = make_loader(ds, batch_size=8, shuffle=False, workers=1 if backend == "thread" else 0, backend=backend)  # type: ignore[arg-type]
    (images, states), actions = next(iter(loader))
    assert tuple(images.shape) == (8, 2, 3, 32, 32) and str(images.dtype) == "torch.float32"  # ImageNet-normalised
    assert tuple(states.shape) == (8, 14) and tuple(actions.shape) == (8, 7)
    wrist_only = ShardDataset(shard, split="all", image_size=32)
    first, _ = make_loader(wrist_only, batch_size=8, shuffle=False, workers=0).__iter__().__next__()
    assert np.allclose(images[:, 1].numpy(), first.numpy())  # the second camera asked for is the wrist


def test_cameras_it_does_not_have_and_wrist_only_views_are_refused(shard: Shard) -> None:
    with pytest.raises(DatasetError, match="it has: wrist, scene"):
        ShardDataset(shard, cameras=("wrist", "top"))
    with pytest.raises(DatasetError, match="rotate90, mirror turn the wrist camera's view"):
        ShardDataset(shard, cameras=("wrist", "scene"), rotate90=True, mirror=True)


def test_state_of_a_plain_shard_is_the_pose_and_its_action_the_twist(shard: Shard, tmp_path: Path, ros2_mcap) -> None:  # type: ignore[no-untyped-def]
    plain = ros2_mcap(frames=120, button=[(0, True)], session_id="p" * 32)
    slice_sessions(SliceConfig((plain,), tmp_path, (10.0,)), warn=lambda line: None)
    ds = ShardDataset(tmp_path / "cup-10", split="all", image_size=32, state=True)
    (images, states), actions = ds.__getitems__([0, 1])
    assert ds.state_names == STATE_NAMES[:7] and tuple(states.shape) == (2, 7) and tuple(actions.shape) == (2, 6)
    assert tuple(images.shape) == (2, 3, 32, 32)
