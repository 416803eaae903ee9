"""The chunk policy's data (`demotape.dataset.ChunkDataset`): every camera at the tick, the state, the wrench history
and the next K actions of the same demo, masked past its end; the input statistics from the training split alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demotape.dataset import (
    ChunkDataset,
    DatasetError,
    Shard,
    chunk_state,
    decode_image,
    demo_chunks,
    make_loader,
    shard_cameras,
)
from tests.trainer._chunk_shard import CLOSE_AT, DEMO


def test_demo_chunks_stop_at_each_demos_end_and_never_cross_into_the_next() -> None:
    demos = np.array([0, 0, 0, 1, 1, 0])  # rows out of order: the last one is demo 0's first
    stamps = np.array([20, 30, 40, 10, 20, 10])
    rows, mask = demo_chunks(demos, stamps, range(3))
    assert rows[5].tolist() == [5, 0, 1] and mask[5].tolist() == [1, 1, 1]
    assert rows[1].tolist() == [1, 2, 2] and mask[1].tolist() == [1, 1, 0]  # demo 0's last row repeated, masked
    assert rows[2].tolist() == [2, 2, 2] and mask[2].tolist() == [1, 0, 0]
    assert rows[3].tolist() == [3, 4, 4] and mask[3].tolist() == [1, 1, 0]  # demo 1, not demo 0's rows
    history, kept = demo_chunks(demos, stamps, range(-2, 1))
    assert history[0].tolist() == [5, 5, 0] and kept[0].tolist() == [0, 1, 1]  # the demo's first row before it


def test_a_chunk_holds_the_next_actions_of_its_demo_and_its_mask_ends_with_the_demo(chunk_shard: Path) -> None:
    ds = ChunkDataset(chunk_shard, "train", 32, ("wrist", "scene"), chunk=5, wrench_history=3)
    table = Shard(chunk_shard).table(["split", "vx", "gripper", "demo_index"])
    train = np.array(table.column("split").to_pylist()) == "train"
    vx = table.column("vx").to_numpy()[train]
    grip = table.column("gripper").to_numpy()[train]
    assert len(ds) == train.sum() == 4 * DEMO
    (images, states, wrenches), targets = ds.__getitems__([0, DEMO - 3, DEMO - 1])
    assert tuple(images.shape) == (3, 2, 3, 32, 32) and tuple(states.shape) == (3, 10)
    assert tuple(wrenches.shape) == (3, 3, 6) and tuple(targets.shape) == (3, 5, 8)
    mask = targets[..., -1].numpy()
    assert mask.tolist() == [[1] * 5, [1, 1, 1, 0, 0], [1, 0, 0, 0, 0]]
    physical = targets[0, :, 0].numpy() * ds.twist_std[0] + ds.twist_mean[0]
    np.testing.assert_allclose(physical, vx[:5], atol=1e-6)
    np.testing.assert_array_equal(targets[1, :3, 6].numpy(), grip[DEMO - 3 : DEMO])
    # Past the end: the demo's last action, masked, never the next demo's first (vx jumps there).
    np.testing.assert_allclose(targets[1, 3:, 0].numpy(), targets[1, 2, 0].numpy(), atol=0)
    assert ds.action_names[-1] == "gripper" and ds.has_gripper


def test_the_wrench_history_is_the_last_ticks_of_the_demo_oldest_first(chunk_shard: Path) -> None:
    ds = ChunkDataset(chunk_shard, "train", 32, ("wrist",), chunk=2, wrench_history=4)
    (_, _, wrenches), _ = ds.__getitems__([0, 2, CLOSE_AT])
    w = wrenches.numpy()
    np.testing.assert_allclose(w[0, :, 3], [0.0] * 4, atol=1e-6)  # tx = 0.01 j: the first row repeated
    np.testing.assert_allclose(w[1, :, 3], [0.0, 0.0, 0.01, 0.02], atol=1e-6)
    np.testing.assert_allclose(w[2, :, 2], [0.0, 0.0, 0.0, -4.0], atol=1e-6)  # fz: the press starts this tick


def test_every_camera_is_the_rows_own_frame(chunk_shard: Path) -> None:
    shard = Shard(chunk_shard)
    assert shard_cameras(shard) == ("wrist", "scene")
    ds = ChunkDataset(shard, "all", 32, ("scene", "wrist"), chunk=1)
    (images, _, wrenches), _ = ds.__getitems__([7])
    table = shard.table(["image", "image_scene"])
    for c, column in enumerate(("image_scene", "image")):
        want = decode_image(table.column(column)[7].as_py(), 32).transpose(2, 0, 1)
        np.testing.assert_array_equal(images[0, c].numpy(), want)
    assert tuple(wrenches.shape) == (1, 0, 6)


def test_input_statistics_come_from_the_training_split_alone(chunk_shard: Path) -> None:
    shard = Shard(chunk_shard)
    train, val = (ChunkDataset(shard, s, 32, chunk=1, wrench_history=1) for s in ("train", "val"))
    table = shard.table(["split", "wrench_tx", *(f"pose_{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw"))])
    is_train = np.array(table.column("split").to_pylist()) == "train"
    tx = table.column("wrench_tx").to_numpy()
    assert train.wrench_mean[3] == pytest.approx(tx[is_train].mean(), rel=1e-5)
    assert train.wrench_std[3] == pytest.approx(tx[is_train].std(), rel=1e-5)
    np.testing.assert_array_equal(val.wrench_mean, train.wrench_mean)  # the validation split uses the same
    y = table.column("pose_y").to_numpy()  # 0.1 q0: each demo's own
    assert train.state_mean[1] == pytest.approx(y[is_train].mean(), rel=1e-5)
    assert abs(y.mean() - y[is_train].mean()) > 1e-4  # all rows' mean is another (by 5e-4 m here)
    np.testing.assert_array_equal(val.state_mean, train.state_mean)
    assert train.wrench_std[0] == pytest.approx(0.1)  # fx never varies: its floor, not 1e-6


def test_chunk_state_is_position_and_two_rotation_columns_the_same_for_q_and_minus_q() -> None:
    down = (0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0)  # looking straight down: 180 degrees about x
    flipped = (0.4, 0.0, 0.3, -1.0, 0.0, 0.0, 0.0)
    state = chunk_state([down, flipped], [0.05, 0.05])
    np.testing.assert_allclose(state[0], [0.4, 0.0, 0.3, 1, 0, 0, 0, -1, 0, 0.05], atol=1e-6)
    np.testing.assert_array_equal(state[0], state[1])
    quarter = chunk_state([(0, 0, 0, 0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4))])  # 90 degrees about z
    np.testing.assert_allclose(quarter[0, 3:], [0, 1, 0, -1, 0, 0], atol=1e-6)


def test_the_loader_batches_chunks_on_threads(chunk_shard: Path) -> None:
    ds = ChunkDataset(chunk_shard, "train", 32, ("wrist", "scene"), chunk=4, wrench_history=2)
    loader = make_loader(ds, 16, shuffle=True, workers=2, seed=1, backend="thread")
    (images, states, wrenches), targets = next(iter(loader))
    assert str(images.dtype) == "torch.float32" and tuple(images.shape) == (16, 2, 3, 32, 32)
    assert (
        tuple(states.shape) == (16, 10) and tuple(wrenches.shape) == (16, 2, 6) and tuple(targets.shape) == (16, 4, 8)
    )


def test_what_a_shard_lacks_is_refused_naming_what_it_has(chunk_shard: Path, toy_shard: Path) -> None:
    with pytest.raises(DatasetError, match="got \\['side'\\]; it has: wrist, scene"):
        ChunkDataset(chunk_shard, cameras=("side",))
    with pytest.raises(DatasetError, match="has no wrench columns"):
        ChunkDataset(toy_shard, wrench_history=2)
    with pytest.raises(DatasetError, match="no flange pose"):
        ChunkDataset(toy_shard)  # the toy session records no /robot/ee_pose
