"""Loading a shard for a chunking policy (docs/trainer.md, "The chunk policy"): per row, every camera's image at
that tick, the robot's state, a short history of the wrench, and the next K commanded actions of the same demo
with a mask that is 0 past the demo's end.

A row is a tick (a wrist camera frame, docs/dataset.md); a demo is the rows of one (session_id, demo_index),
in stamp order. The chunk of a row is that row's action and the next K - 1 rows' of its demo: a chunk never
crosses into the next demo, whose first frames show the arm back at a start it was put at, not moved to. Past
the demo's end the targets repeat its last action and the mask is 0, so the loss ignores them (ACT's padding).
The wrench history is the H rows up to and including this one, oldest first, the demo's first row repeated
before its start: what a deployment holds at a trial's first ticks when it fills its history with the first
reading. The state and the wrench stay in physical units here: the model normalises them by the training
split's statistics, which this dataset computes (`state_mean` ... `wrench_std`, each std at least a floor in
its units, `STATE_STD_FLOOR`, `WRENCH_STD_FLOOR`) and the checkpoint keeps.

The state is the flange position and its orientation as the first two columns of its rotation matrix
(`chunk_state`): a quaternion's q and -q are one orientation, and the flange looking straight down (the cup
task's pose) sits where qw changes sign, so a quaternion input would jump there; the two columns are
continuous and unique (Zhou et al., "On the continuity of rotation representations", 2019).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pyarrow as pa

from demotape.robot.task.rig import WRIST_CAMERA

from ._sensor_columns import GRIPPER_COLUMN, OPENING_COLUMN, WRENCH_COLUMNS
from ._split_rows import jpeg_buffer
from ._views import Augment, shift_colours
from ._write import POSE_COLUMNS, TWIST_COLUMNS
from .errors import DatasetError
from .loader import Views, resize_square
from .shard import Shard

F32 = npt.NDArray[np.float32]
I64 = npt.NDArray[np.int64]
POSE_STATE_NAMES = ("x", "y", "z", "r11", "r21", "r31", "r12", "r22", "r32")  # position, rotation columns 1 and 2
# The least std each input is divided by, in its units: a component the demos never vary (the toy's z, a level
# flange's rotation, an unloaded torque) would be divided by the twist's floor of 1e-6, and a millimetre or a
# tenth of a newton at deployment would then be a thousand standard deviations. 1 cm, 0.01 of a unit rotation
# column, 1 mm of opening, 0.1 N and 0.01 N m are under what the demos vary where they vary at all.
STATE_STD_FLOOR = (0.01,) * 3 + (0.01,) * 6 + (0.001,)
WRENCH_STD_FLOOR = (0.1,) * 3 + (0.01,) * 3


def chunk_state(poses_xyzw: npt.ArrayLike, openings: npt.ArrayLike | None = None) -> F32:
    """The chunk policy's state from flange poses: N x 9 (x, y, z [m] in the base frame, then the rotation
    matrix's first and second columns), N x 10 with the gripper opening [m] last.

    Args:
        poses_xyzw: N x 7 flange poses, position then quaternion (x, y, z, w), as `robot.Pose` and a shard's
            pose_* columns hold them; the quaternion need not be unit length.
        openings: N gripper openings [m], or None without a gripper.
    """
    p = np.asarray(poses_xyzw, dtype=np.float64).reshape(-1, 7)
    q = p[:, 3:] / np.linalg.norm(p[:, 3:], axis=1, keepdims=True)
    x, y, z, w = q.T
    col1 = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
    col2 = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=1)
    parts = [p[:, :3], col1, col2]
    if openings is not None:
        parts.append(np.asarray(openings, dtype=np.float64).reshape(-1, 1))
    return np.concatenate(parts, axis=1).astype(np.float32)


def demo_chunks(demo_ids: npt.ArrayLike, stamps: npt.ArrayLike, offsets: Sequence[int]) -> tuple[I64, F32]:
    """Per row and offset, the row `offset` ticks on in the same demo (rows in stamp order), clamped to the demo's
    first and last rows, and whether it exists (1) or was clamped (0).

    Args:
        demo_ids: N demo numbers (equal for the rows of one demo).
        stamps: N capture stamps [ns] (the order within a demo).
        offsets: the ticks to look at, e.g. range(K) (the chunk) or range(1 - H, 1) (the history).

    Returns:
        N x len(offsets) row indices, and the N x len(offsets) mask.
    """
    demo_ids, stamps = np.asarray(demo_ids, dtype=np.int64), np.asarray(stamps, dtype=np.int64)
    order = np.lexsort((stamps, demo_ids))
    demos = demo_ids[order]
    n = len(order)
    position = np.arange(n)
    first = np.searchsorted(demos, demos, side="left")  # the demo's first and last positions in `order`
    last = np.searchsorted(demos, demos, side="right") - 1
    rows = np.empty((n, len(offsets)), dtype=np.int64)
    mask = np.empty((n, len(offsets)), dtype=np.float32)
    for k, offset in enumerate(offsets):
        at = position + offset
        mask[order, k] = (at >= first) & (at <= last)
        rows[order, k] = order[np.clip(at, first, last)]
    return rows, mask


def _demo_ids(table: pa.Table) -> I64:
    """A number per row for its demo, (session_id, demo_index)."""
    sessions = np.asarray(table.column("session_id").to_pylist(), dtype=object)
    indices = table.column("demo_index").to_numpy(zero_copy_only=False)
    keys = [f"{s}/{i}" for s, i in zip(sessions, indices, strict=True)]
    _, ids = np.unique(np.asarray(keys), return_inverse=True)
    return ids.astype(np.int64)


def _matrix(table: pa.Table, columns: Sequence[str]) -> npt.NDArray[np.float64]:
    return np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in columns], axis=1).astype(np.float64)


def _stats(values: npt.NDArray[Any], floor: Sequence[float]) -> tuple[F32, F32]:
    """Mean and std per column, each std at least its `floor`."""
    least = np.asarray(floor[: values.shape[1]], dtype=np.float64)
    if not len(values):
        return np.zeros(values.shape[1], np.float32), np.ones(values.shape[1], np.float32)
    return values.mean(axis=0).astype(np.float32), np.maximum(values.std(axis=0), least).astype(np.float32)


def shard_cameras(shard: Shard) -> tuple[str, ...]:
    """The cameras a shard's rows hold: the wrist camera, then those of the manifest's `sensors`."""
    return (WRIST_CAMERA, *(c["name"] for c in (shard.meta.sensors or {}).get("cameras", [])))


def shard_has_wrench(shard: Shard) -> bool:
    """Whether a shard's rows hold the wrist wrench (`wrench_fx` ... `wrench_tz`)."""
    return set(WRENCH_COLUMNS) <= set(shard.table_columns())


def _camera_columns(shard: Shard, cameras: Sequence[str]) -> list[str]:
    """The JPEG columns of `cameras`.

    Raises:
        DatasetError: a camera the shard does not have, a repeat or none (naming the ones it has).
    """
    listed = {c["name"]: c["column"] for c in (shard.meta.sensors or {}).get("cameras", [])}
    known = {WRIST_CAMERA: "image", **listed}
    if not cameras or len(set(cameras)) != len(cameras) or any(c not in known for c in cameras):
        raise DatasetError(
            f"{shard.path}: cameras must name each of its cameras at most once, got {list(cameras)}; "
            f"it has: {', '.join(known)}"
        )
    return [known[c] for c in cameras]


class ChunkDataset:
    """One split of a shard as a chunking policy trains on it; `make_loader` batches it (`backend="thread"` or
    "process").

    A batch is ((images, states, wrenches), targets): images B x C x 3 x S x S uint8 RGB (C cameras, in the
    order asked), states B x D_s float32 physical (`state_names`), wrenches B x H x 6 float32 physical [N, N m]
    (tool0 frame, oldest first; B x 0 x 6 with `wrench_history` 0), targets B x K x (A + 1): the normalised twist
    (`twist_mean`, `twist_std`), then, where the shard has a gripper, its command (0 open .. 1 closed, as
    recorded), then the mask (1 inside the demo, 0 past its end).

    Args:
        shard: the shard (or its directory).
        split: "train", "val" or "all".
        image_size: model input size [px] (square).
        cameras: the cameras to load, by name (`shard_cameras`).
        chunk: K, the actions per target: this tick's and the next K - 1.
        wrench_history: H, the ticks of wrench per row (0: none; the shard must have a wrench otherwise).
        twist_std: the 6 scales the twist targets are divided by (None: the shard's per-axis training std).
        augment: photometric augmentation of every image (its own draw per camera), or None.
        seed: seeds the augmentation (with the epoch and the row).
        cache: keep each row's decoded, resized images after their first decode.

    Raises:
        DatasetError: a camera the shard lacks, a wrench history on a shard without a wrench, a row without a
            flange pose, or settings out of range.
    """

    def __init__(
        self,
        shard: Shard | str,
        split: str = "train",
        image_size: int = 96,
        cameras: Sequence[str] = (WRIST_CAMERA,),
        chunk: int = 20,
        wrench_history: int = 0,
        twist_std: Any = None,
        augment: Augment | None = None,
        seed: int = 0,
        cache: bool = False,
    ) -> None:
        self.shard = shard if isinstance(shard, Shard) else Shard(shard)
        if split not in ("train", "val", "all") or chunk < 1 or wrench_history < 0 or not 16 <= image_size <= 1024:
            raise DatasetError(
                f"ChunkDataset: split train|val|all, chunk >= 1, wrench_history >= 0 and image_size in [16, 1024] "
                f"px, got {split!r}, {chunk}, {wrench_history}, {image_size}"
            )
        if wrench_history and not shard_has_wrench(self.shard):
            raise DatasetError(f"{self.shard.path} has no wrench columns: train it with a wrench history of 0")
        self.cameras, self.chunk, self.wrench_history = tuple(cameras), chunk, wrench_history
        self.image_size, self.augment, self.seed, self.epoch = image_size, augment, seed, 0
        images = _camera_columns(self.shard, self.cameras)
        have = set(self.shard.table_columns())
        self.has_gripper = GRIPPER_COLUMN in have
        opening = [OPENING_COLUMN] if OPENING_COLUMN in have else []
        wrench = list(WRENCH_COLUMNS) if wrench_history else []
        poses = [f"pose_{c}" for c in POSE_COLUMNS]
        numbers = [*TWIST_COLUMNS, *poses, *opening, *wrench, *([GRIPPER_COLUMN] if self.has_gripper else [])]
        table = self.shard.table(["session_id", "demo_index", "stamp_ns", "split", *images, *numbers])
        self._fit_stats(table, poses, opening, wrench)
        if split != "all":
            table = table.filter(np.array(table.column("split").to_pylist()) == split)
        self._buffers = [jpeg_buffer(table, c) for c in images]
        self.states = self._states(table, poses, opening, split)
        self.wrenches = (
            _matrix(table, wrench).astype(np.float32) if wrench else np.zeros((table.num_rows, 0), np.float32)
        )
        twists = _matrix(table, TWIST_COLUMNS)
        self.twist_mean = np.asarray(self.shard.meta.twist_mean, dtype=np.float32)
        self.twist_std = np.asarray(self.shard.meta.twist_std if twist_std is None else twist_std, dtype=np.float32)
        actions = ((twists - self.twist_mean) / self.twist_std).astype(np.float32)
        if self.has_gripper:
            actions = np.concatenate([actions, _matrix(table, [GRIPPER_COLUMN]).astype(np.float32)], axis=1)
        self._actions = actions
        demos, stamps = _demo_ids(table), table.column("stamp_ns").to_numpy()
        self.chunk_rows, self.chunk_mask = demo_chunks(demos, stamps, range(chunk))
        self.history_rows, _ = demo_chunks(demos, stamps, range(1 - max(wrench_history, 1), 1))
        self._cache = np.empty(self.batch_shape(table.num_rows), np.uint8) if cache else None
        self._cached = np.zeros(table.num_rows, dtype=bool)

    def _fit_stats(self, table: pa.Table, poses: list[str], opening: list[str], wrench: list[str]) -> None:
        """The state's and the wrench's mean and std over the shard's training rows (all rows where none are)."""
        train = np.array(table.column("split").to_pylist()) == "train"
        fit = table.filter(train) if train.any() else table
        states = self._states(fit, poses, opening, "train")
        self.state_mean, self.state_std = _stats(states, STATE_STD_FLOOR)
        # Without the wrench: zeros and ones, what a net that reads none keeps in its buffers.
        self.wrench_mean, self.wrench_std = _stats(
            _matrix(fit, wrench) if wrench else np.zeros((0, 6)), WRENCH_STD_FLOOR
        )

    def _states(self, table: pa.Table, poses: list[str], opening: list[str], split: str) -> F32:
        pose = _matrix(table, poses)
        bad = int((~np.isfinite(pose).all(axis=1) | (np.abs(pose[:, 3:]).sum(axis=1) == 0)).sum())
        if bad:
            raise DatasetError(
                f"{self.shard.path}: {bad} of {len(pose)} {split} rows have no flange pose, and the chunk policy's "
                "state comes from it: record with the arm's pose"
            )
        return chunk_state(pose, _matrix(table, opening)[:, 0] if opening else None)

    @property
    def state_names(self) -> tuple[str, ...]:
        """The state's components: `POSE_STATE_NAMES`, then `gripper_opening` where the shard has it."""
        return POSE_STATE_NAMES + ((OPENING_COLUMN,) if self.states.shape[1] > len(POSE_STATE_NAMES) else ())

    @property
    def action_names(self) -> tuple[str, ...]:
        """Each chunk step's components: vx ... wz, then `gripper` where the shard has one."""
        return (*TWIST_COLUMNS, *((GRIPPER_COLUMN,) if self.has_gripper else ()))

    def __len__(self) -> int:
        return len(self._actions)

    def batch_shape(self, n: int) -> tuple[int, ...]:
        """The shape of n rows' images as decoded: n x C x S x S x 3."""
        return (n, len(self.cameras), self.image_size, self.image_size, 3)

    def channels_first(self, images: Any) -> Any:
        """Decoded images (torch, channels last) as B x C x 3 x S x S."""
        return images.permute(0, 1, 4, 2, 3)

    def views(self, indices: I64) -> Views:
        """Every row as it is: the spatial views are the wrist camera's alone (`ShardDataset`), not a chunk's."""
        zeros = np.zeros(len(indices), dtype=np.int64)
        return Views(zeros, np.zeros(len(indices), dtype=bool), zeros)

    def decode_rows(self, indices: I64, out: npt.NDArray[np.uint8], views: Views, ks: Iterable[int]) -> None:
        """Decodes rows `indices[k]` into `out[k]` (C x S x S x 3) for each k of `ks`."""
        del views
        for k in ks:
            row = int(indices[k])
            if self._cache is not None and self._cached[row]:
                out[k] = self._cache[row]
            else:
                for c, (offsets, blob) in enumerate(self._buffers):
                    image = cv2.imdecode(blob[offsets[row] : offsets[row + 1]], cv2.IMREAD_COLOR)
                    if image is None:
                        raise DatasetError(f"row {row} of {self.shard.path} holds an image that is not a JPEG")
                    cv2.cvtColor(resize_square(image, self.image_size), cv2.COLOR_BGR2RGB, dst=out[k, c])
                if self._cache is not None:
                    self._cache[row] = out[k]
                    self._cached[row] = True
            if self.augment is not None:
                for c in range(len(self.cameras)):
                    rng = np.random.default_rng([self.seed, self.epoch, row, 200 + c])
                    out[k, c] = shift_colours(out[k, c], self.augment, rng)

    def targets(self, indices: I64, quarter_turns: Any = None, flips: Any = None) -> F32:
        """B x K x (A + 1): each row's chunk of normalised actions, then its mask."""
        del quarter_turns, flips
        rows = self.chunk_rows[indices]
        return np.concatenate([self._actions[rows], self.chunk_mask[indices, :, None]], axis=2)

    def inputs(self, images: Any, indices: I64, views: Views) -> Any:
        """A batch's model input: (images, states, wrenches), the last two physical."""
        import torch

        del views
        wrenches = self.wrenches[self.history_rows[indices]] if self.wrench_history else None
        if wrenches is None:
            wrenches = np.zeros((len(indices), 0, 6), np.float32)
        return images, torch.from_numpy(self.states[indices]), torch.from_numpy(np.ascontiguousarray(wrenches))

    def __getitems__(self, indices: list[int]) -> tuple[Any, Any]:
        """A whole batch: ((images, states, wrenches), targets) as the class docstring says."""
        import torch

        rows = np.asarray(indices, dtype=np.int64)
        out = np.empty(self.batch_shape(len(rows)), np.uint8)
        views = self.views(rows)
        self.decode_rows(rows, out, views, range(len(rows)))
        images = self.channels_first(torch.from_numpy(out))
        return self.inputs(images, rows, views), torch.from_numpy(self.targets(rows))
