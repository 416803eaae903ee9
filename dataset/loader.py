"""Loading a shard for training: a torch Dataset and a DataLoader that yields normalised batches.

`ShardDataset` items are (image, twist): the JPEG decoded with OpenCV, resized to the model input, as a
3xHxW uint8 RGB tensor, and the twist normalised by the shard's training-split stats. `make_loader` batches
them in worker processes and applies ImageNet mean/std to each batch in the consumer, so workers ship
uint8 (a quarter of the bytes of float32) and normalisation runs once per batch, vectorised (on the
training device when one is given). Photometric augmentation (brightness, contrast, saturation, noise)
and `channel_shuffle` (the colour channels in another order) leave the label as it is; the spatial ones
change image and twist together: `rotate90` turns both by quarter turns about the optical axis
(`rotate_twist`), `mirror` flips the image across the camera's x axis and mirrors the twist with it
(`mirror_twist`, for a task whose target and goal are mirror-symmetric). A warp would change what the
twist means.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Literal, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from ._sensor_rows import SensorRows, decode_cameras, refuse_views, sensor_columns
from ._split_rows import down_vectors, gripper_column, gripper_labels, jpeg_buffer, split_rows
from ._thread_batches import Rows, ThreadBatches
from ._views import CHANNEL_ORDERS, Augment, mirror_twist, mirror_vectors, rotate_twist, shift_colours, turn_vectors
from ._write import POSE_COLUMNS, TWIST_COLUMNS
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


def resize_square(image: npt.NDArray[Any], size: int) -> npt.NDArray[np.uint8]:
    """Resizes an HxWxC image to size x size (area interpolation when shrinking, bilinear when growing).

    Training (the loader) and deployment (the trainer's Policy) both go through this, so a policy sees
    images prepared exactly as in training.
    """
    if image.shape[0] == size and image.shape[1] == size:
        return image
    shrink = image.shape[0] > size
    out = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return np.asarray(out, dtype=np.uint8)


def decode_image(jpeg: bytes | memoryview, size: int) -> npt.NDArray[np.uint8]:
    """JPEG bytes -> size x size x 3 uint8 RGB."""
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError("a shard image is not a decodable JPEG")
    return np.asarray(resize_square(image, size)[:, :, ::-1], dtype=np.uint8)  # BGR -> RGB


def normalize_image(rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
    """HxWx3 uint8 RGB -> 3xHxW float32, ImageNet-normalised (the per-image form of `normalize_batch`)."""
    x = (rgb.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def normalize_batch(images: Any) -> Any:
    """Bx3xHxW uint8 tensor -> float32, ImageNet-normalised, on the tensor's device."""
    torch = _torch()
    scale = torch.as_tensor(1.0 / (255.0 * IMAGENET_STD), device=images.device).view(1, 3, 1, 1)
    shift = torch.as_tensor(-IMAGENET_MEAN / IMAGENET_STD, device=images.device).view(1, 3, 1, 1)
    # One float copy (which also makes a channels-last batch contiguous), then in place: about 3x faster on
    # CPU than (x.float() - mean) / std, which allocates twice and broadcasts over strided channels.
    out = torch.empty(images.shape, dtype=torch.float32, device=images.device)
    out.copy_(images)
    return out.mul_(scale).add_(shift)


class Views(NamedTuple):
    """What each row of a batch shows this epoch (`ShardDataset.views`): its quarter turns, whether it is
    flipped, and the index of its order of colour channels (`CHANNEL_ORDERS`)."""

    turns: npt.NDArray[np.int64]
    flips: npt.NDArray[np.bool_]
    orders: npt.NDArray[np.int64]


def _check_options(correction_weight: float, split: str, image_size: int) -> None:
    """Refuses a `ShardDataset`'s options out of range, naming the option."""
    if not (correction_weight >= 1 and round(correction_weight) == correction_weight):
        raise DatasetError(f"correction_weight must be a whole number >= 1, got {correction_weight}")
    if split not in ("train", "val", "all"):
        raise DatasetError(f"split must be train, val or all, got {split!r}")
    if not 16 <= image_size <= 1024:
        raise DatasetError(f"image_size must be in [16, 1024] px, got {image_size}")


class ShardDataset:
    """A map-style torch Dataset over one split of a shard.

    Args:
        shard: the shard (or its directory).
        split: "train", "val" or "all".
        image_size: model input size [px] (square).
        augment: photometric augmentation, or None.
        seed: seeds augmentation (each worker and epoch draws its own stream from it).
        cache: keep each image's decoded, resized pixels after its first decode (len x S x S x 3 bytes), so
            later epochs skip the JPEG decode; augmentation still applies per epoch on top of the cache
            (the cache lives in this process: the thread backend shares it, worker processes each fill their own).
        twist_std: the 6 scales targets are divided by (None: the shard's per-axis training-split std).
        rotate90: turn each image by a random multiple of 90 degrees (seeded per seed, epoch and row) and
            its twist with it (`rotate_twist`): four label-consistent views of every state.
        mirror: flip half the images (drawn per seed, epoch and row) across the camera's x axis and mirror
            their twists (`mirror_twist`), before any quarter turn: two views of every state, for a task whose
            goal says it is mirror-symmetric (`GoalSpec.mirror`).
        correction_weight: sampling weight of rows whose origin is "correction" (an operator's takeover in
            deployment), as IWR re-weights interventions: each such row appears round(W) times per epoch.
        channel_shuffle: show each image with its colour channels in one of the six orders (drawn per seed,
            epoch and row), the twist unchanged: the same state in a world whose colours are permuted, a
            demonstration too where the task's scenes are drawn alike in every channel (every colour of
            target, table and clutter equally likely, as cup-varied's variation draws them).
        down: items also carry which way is down in the camera's frame at each row (from its flange pose,
            `demotape.robot.down_in_flange`), turned and mirrored with the image: a batch is then
            ((images, downs), twists).
        cameras: the cameras to load, by name (`wrist` and those of the manifest's `sensors`), e.g.
            ("wrist", "scene"): each item's images are then K x 3 x H x W uint8 (a batch B x K x 3 x H x W), in this
            order; None: the wrist camera alone, 3 x H x W, as always.
        state: items also carry the state vector (float32, normalised by the training rows' mean and std:
            `state_mean`, `state_std`; `states` holds the physical values), its components named in
            `state_names`: the flange pose, then the wrench and the gripper opening where the shard has them. A
            batch is then ((images, states), actions).
        With `cameras` or `state`, the action is the twist then, where the shard has a gripper, the gripper
        command normalised by its training rows' stats (`action_names`; 6 or 7 components); `rotate90`, `mirror`
        and `down` are the wrist camera's alone and are refused with them.
        gripper: the targets also carry the shard's `gripper` command after the twist (0 open .. 1 closed, as
            recorded: not normalised), left as it is by `rotate90` and `mirror` (a turned view holds the same grasp);
            refused with `cameras` or `state` (their action has it) and on a shard without the column.
    """

    def __init__(
        self,
        shard: Shard | str | Path,
        split: Split = "train",
        image_size: int = 224,
        augment: Augment | None = None,
        seed: int = 0,
        cache: bool = False,
        twist_std: Any = None,
        rotate90: bool = False,
        correction_weight: float = 1.0,
        mirror: bool = False,
        channel_shuffle: bool = False,
        down: bool = False,
        cameras: tuple[str, ...] | None = None,
        state: bool = False,
        gripper: bool = False,
    ) -> None:
        self.shard = shard if isinstance(shard, Shard) else Shard(shard)
        _check_options(correction_weight, split, image_size)
        poses = [f"pose_{c}" for c in POSE_COLUMNS[3:]] if down else []  # the flange's orientation
        columns = None
        if cameras is not None or state:
            refuse_views(rotate90, mirror, down)
            columns = sensor_columns(self.shard, cameras, state)
        extra = [] if columns is None else [c for c in columns.read() if c != "image"]
        grip = gripper_column(self.shard, columns is not None) if gripper else []
        table, self.corrections = split_rows(self.shard, split, correction_weight, poses + extra + grip)
        self._offsets, self._blob = jpeg_buffer(table)
        twists = np.stack([table.column(c).to_numpy() for c in TWIST_COLUMNS], axis=1).astype(np.float32)
        meta = self.shard.meta
        self.twist_mean = np.asarray(meta.twist_mean, dtype=np.float32)
        self.twist_std = np.asarray(meta.twist_std if twist_std is None else twist_std, dtype=np.float32)
        self.twists = twists  # physical units [m/s, rad/s]
        self.downs = down_vectors(self.shard, table, poses, split) if down else None
        self._targets = (twists - self.twist_mean) / self.twist_std
        self.grippers = gripper_labels(self.shard, table, split) if gripper else None  # in [0, 1]
        self.image_size = image_size
        self.augment = augment
        self.rotate90 = rotate90
        self.mirror = mirror
        self.channel_shuffle = channel_shuffle
        self.seed = seed
        self.epoch = 0  # set by the loader; with seed and row, it seeds each item's augmentation
        # Opted in: every camera's JPEG buffer, the states and the gripper actions (None: today's items).
        self._cameras = None if cameras is None or columns is None else [jpeg_buffer(table, c) for c in columns.images]
        self._sensors = SensorRows(self.shard, table, columns) if columns is not None else None
        self.state_names = columns.state_names if columns is not None else ()
        self.action_names = columns.action_names if columns is not None else TWIST_COLUMNS
        self._cache = np.empty(self.batch_shape(len(self._targets)), np.uint8) if cache else None
        self._cached = np.zeros(len(self._targets), dtype=bool)

    def __len__(self) -> int:
        return len(self._targets)

    def batch_shape(self, n: int) -> tuple[int, ...]:
        """The shape of n rows' images as decoded: n x S x S x 3, or n x K x S x S x 3 with `cameras`."""
        size = self.image_size
        return (n, size, size, 3) if self._cameras is None else (n, len(self._cameras), size, size, 3)

    def channels_first(self, images: Any) -> Any:
        """A batch of decoded images (torch, channels last) as B x 3 x H x W (B x K x 3 x H x W with `cameras`)."""
        return images.permute(0, 3, 1, 2) if self._cameras is None else images.permute(0, 1, 4, 2, 3)

    @property
    def states(self) -> npt.NDArray[np.float32] | None:
        """The rows' state vectors in physical units [m, N, N m] (`state_names`), None without `state`."""
        return None if self._sensors is None or not self.state_names else self._sensors.states

    @property
    def state_mean(self) -> npt.NDArray[np.float32] | None:
        """The state's mean over the shard's training rows, None without `state`."""
        return None if self._sensors is None or not self.state_names else self._sensors.state_mean

    @property
    def state_std(self) -> npt.NDArray[np.float32] | None:
        """The state's std over the shard's training rows (at least 1e-6), None without `state`."""
        return None if self._sensors is None or not self.state_names else self._sensors.state_std

    def jpeg(self, index: int) -> bytes:
        """The stored JPEG bytes of row `index`."""
        return self._blob[self._offsets[index] : self._offsets[index + 1]].tobytes()

    def _decode_into(
        self, index: int, dst: npt.NDArray[np.uint8], quarter_turns: int = 0, flip: bool = False, order: int = 0
    ) -> None:
        """Decodes row `index` into dst (HxWx3 uint8 RGB), augmenting if asked, puts its channels in
        `CHANNEL_ORDERS[order]`, then flips it (`flip`) and turns it by `quarter_turns` (the batch draws these
        once, for the images and their twists alike)."""
        if self._cache is not None and self._cached[index]:
            dst[...] = self._cache[index]
        else:
            image = cv2.imdecode(self._blob[self._offsets[index] : self._offsets[index + 1]], cv2.IMREAD_COLOR)
            if image is None:
                raise DatasetError(f"row {index} of {self.shard.path} is not a decodable JPEG")
            cv2.cvtColor(
                resize_square(image, self.image_size), cv2.COLOR_BGR2RGB, dst=dst
            )  # the colour swap is the copy into the batch
            if self._cache is not None:
                self._cache[index] = dst
                self._cached[index] = True
        if self.augment is not None:
            # Seeded per (seed, epoch, row): the same run augments the same way, whichever thread or worker.
            dst[...] = shift_colours(dst, self.augment, np.random.default_rng([self.seed, self.epoch, index]))
        if order:
            dst[...] = dst[..., CHANNEL_ORDERS[order]]  # fancy indexing copies first
        if flip:
            dst[...] = dst[::-1].copy()
        if quarter_turns:
            dst[...] = np.rot90(dst.copy(), quarter_turns)

    def _decode_cameras(self, index: int, dst: npt.NDArray[np.uint8], order: int = 0) -> None:
        """Decodes row `index` of every camera asked for into dst (K x S x S x 3 uint8 RGB), augmenting each
        image (its own draw) and putting its channels in `CHANNEL_ORDERS[order]`."""
        assert self._cameras is not None
        if self._cache is not None and self._cached[index]:
            dst[...] = self._cache[index]
        else:
            decode_cameras(self._decode_jpeg, self._cameras, index, dst)
            if self._cache is not None:
                self._cache[index] = dst
                self._cached[index] = True
        for k in range(len(dst)):
            if self.augment is not None:
                rng = np.random.default_rng([self.seed, self.epoch, index] + ([] if k == 0 else [100 + k]))
                dst[k] = shift_colours(dst[k], self.augment, rng)
            if order:
                dst[k] = dst[k][..., CHANNEL_ORDERS[order]]

    def _decode_jpeg(self, jpeg: npt.NDArray[np.uint8], dst: npt.NDArray[np.uint8]) -> None:
        image = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
        if image is None:
            raise DatasetError(f"a row of {self.shard.path} holds an image that is not a decodable JPEG")
        cv2.cvtColor(resize_square(image, self.image_size), cv2.COLOR_BGR2RGB, dst=dst)

    def _quarter_turns(self, indices: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """How many quarter turns `rotate90` gives each row this epoch (zeros when it is off)."""
        if not self.rotate90:
            return np.zeros(len(indices), dtype=np.int64)
        return np.array([np.random.default_rng([self.seed, self.epoch, int(i), 90]).integers(4) for i in indices])

    def _flips(self, indices: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """Which rows `mirror` flips this epoch (none when it is off)."""
        if not self.mirror:
            return np.zeros(len(indices), dtype=bool)
        return np.array([np.random.default_rng([self.seed, self.epoch, int(i), 2]).integers(2) == 1 for i in indices])

    def _orders(self, indices: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """Which of `CHANNEL_ORDERS` `channel_shuffle` gives each row this epoch (0, RGB, when it is off)."""
        if not self.channel_shuffle:
            return np.zeros(len(indices), dtype=np.int64)
        return np.array(
            [np.random.default_rng([self.seed, self.epoch, int(i), 3]).integers(len(CHANNEL_ORDERS)) for i in indices]
        )

    def views(self, indices: npt.NDArray[np.int64]) -> Views:
        """The view each row of `indices` shows this epoch: one draw for a batch's images and its twists, whichever
        backend assembles it."""
        return Views(self._quarter_turns(indices), self._flips(indices), self._orders(indices))

    def decode_rows(
        self, indices: npt.NDArray[np.int64], out: npt.NDArray[np.uint8], views: Views, ks: Iterable[int]
    ) -> None:
        """Decodes rows `indices[k]` into `out[k]` (for each k of `ks`) as `views` says they show."""
        if self._cameras is not None:
            for k in ks:
                self._decode_cameras(int(indices[k]), out[k], int(views.orders[k]))
            return
        for k in ks:
            self._decode_into(int(indices[k]), out[k], int(views.turns[k]), bool(views.flips[k]), int(views.orders[k]))

    def targets(
        self,
        indices: npt.NDArray[np.int64],
        quarter_turns: npt.NDArray[np.int64],
        flips: npt.NDArray[np.bool_] | None = None,
    ) -> npt.NDArray[np.float32]:
        """The normalised twists of rows `indices`, mirrored where `flips` and then turned by `quarter_turns`,
        as their images are (then each row's gripper label with `gripper`)."""
        flips = np.zeros(len(indices), dtype=bool) if flips is None else flips
        if self._sensors is not None:  # the action: the twist, then the gripper where the shard has one
            return self._sensors.actions(self._targets[indices], indices)
        twists = self._targets[indices]
        if quarter_turns.any() or flips.any():
            physical = rotate_twist(mirror_twist(self.twists[indices], flips), quarter_turns)
            twists = ((physical - self.twist_mean) / self.twist_std).astype(np.float32)
        return twists if self.grippers is None else np.concatenate([twists, self.grippers[indices, None]], axis=1)

    def down_pairs(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float32]]:
        """Every (down vector, normalised twist) pair the split shows, each row under each view it may be
        drawn in (its four quarter turns with `rotate90`, its flip with `mirror`): N x 3 and N x 6, for a fit
        of the twist on which way is down (`TrainConfig.down_linear`). Needs `down`."""
        if self.downs is None:
            raise DatasetError("down_pairs needs the rows' down vectors: make the ShardDataset with down=True")
        rows = np.arange(len(self._targets), dtype=np.int64)
        downs, targets = [], []
        for turn in range(4) if self.rotate90 else (0,):
            for flip in (False, True) if self.mirror else (False,):
                turns, flips = np.full(len(rows), turn, dtype=np.int64), np.full(len(rows), flip)
                downs.append(self._turned_downs(rows, turns, flips))
                targets.append(self.targets(rows, turns, flips)[:, :6])  # the twist's, without a gripper label
        return np.concatenate(downs), np.concatenate(targets)

    def __getitem__(self, index: int) -> tuple[Any, Any]:
        """(3xHxW uint8 RGB image, normalised twist); `make_loader` batches and normalises the images."""
        images, targets = self.__getitems__([index])
        return images[0], targets[0]

    def __getitems__(self, indices: list[int]) -> tuple[Any, Any]:
        """A whole batch at once: (Bx3xHxW uint8 RGB images, Bx6 normalised twists).

        The images are decoded straight into one batch buffer (in shared memory inside a DataLoader
        worker, so handing it to the consumer copies nothing), laid out channels-last.
        """
        torch = _torch()
        batch = torch.empty(self.batch_shape(len(indices)), dtype=torch.uint8)
        if torch.utils.data.get_worker_info() is not None:
            batch.share_memory_()
        out = batch.numpy()
        rows = np.asarray(indices, dtype=np.int64)
        views = self.views(rows)
        self.decode_rows(rows, out, views, range(len(rows)))
        return self.inputs(self.channels_first(batch), rows, views), torch.from_numpy(
            self.targets(rows, views.turns, views.flips)
        )

    def inputs(self, images: Any, indices: npt.NDArray[np.int64], views: Views) -> Any:
        """A batch's model input: the images, or (images, downs) where the items carry which way is down
        (turned and mirrored as their images are), or (images, states) with `state`."""
        if self._sensors is not None and self.state_names:
            return images, _torch().from_numpy(self._sensors.normalised_states[indices])
        if self.downs is None:
            return images
        downs = self._turned_downs(indices, views.turns, views.flips).astype(np.float32)
        return images, _torch().from_numpy(downs)

    def _turned_downs(
        self, indices: npt.NDArray[np.int64], quarter_turns: npt.NDArray[np.int64], flips: npt.NDArray[np.bool_]
    ) -> npt.NDArray[np.float64]:
        """The down vectors of rows `indices`, mirrored and turned as `targets` does their twists."""
        assert self.downs is not None
        return turn_vectors(mirror_vectors(self.downs[indices], flips), quarter_turns)


def _batched(batch: Any) -> Any:
    """The collate step for `ShardDataset.__getitems__`, which returns whole batches already."""
    return batch


class ShardLoader:
    """Iterates (images, twists) batches: Bx3xHxW images and Bx6 float32 normalised twists.

    Wraps a torch DataLoader or a decode thread pool (`.loader`) over a `ShardDataset`. With `normalize`
    the images are float32, ImageNet-normalised per batch after moving to `device`; without, they stay
    uint8 RGB, for a model that normalises its own input (the fast path on a CPU: the loader then does
    only what a bare decode loop does, and the normalisation runs inside the model's forward).
    """

    def __init__(self, loader: Any, device: Any = None, normalize: bool = True, seed: int = 0) -> None:
        self.loader = loader
        self.device = device
        self.normalize = normalize
        self._seed = seed

    @property
    def dataset(self) -> ShardDataset | Rows:
        """The dataset being loaded."""
        return self.loader.dataset

    def __len__(self) -> int:
        return len(self.loader)

    def set_epoch(self, epoch: int) -> None:
        """Reseeds the shuffle order and the augmentation for `epoch` (call before iterating it)."""
        self.dataset.epoch = epoch
        if isinstance(self.loader, ThreadBatches):
            self.loader.epoch = epoch
        elif hasattr(self.loader.sampler, "set_epoch"):
            self.loader.sampler.set_epoch(epoch)
        elif self.loader.generator is not None:
            self.loader.generator.manual_seed(self._seed + epoch)

    def __iter__(self) -> Iterator[tuple[Any, Any]]:
        for inputs, twists in self.loader:
            images, *rest = inputs if isinstance(inputs, tuple) else (inputs,)
            if self.device is not None:
                images, twists = images.to(self.device, non_blocking=True), twists.to(self.device, non_blocking=True)
                rest = [x.to(self.device, non_blocking=True) for x in rest]
            images = normalize_batch(images) if self.normalize else images
            yield ((images, *rest) if rest else images), twists


def make_loader(
    dataset: ShardDataset | Rows,
    batch_size: int = 32,
    shuffle: bool = True,
    workers: int = 2,
    seed: int = 0,
    drop_last: bool = False,
    device: Any = None,
    normalize: bool = True,
    backend: Literal["process", "thread"] = "process",
    rank: int = 0,
    world_size: int = 1,
) -> ShardLoader:
    """Batches of `dataset` decoded by `workers` worker processes or threads, seeded.

    Args:
        dataset: the shard split to load (a `ChunkDataset` for a chunking policy).
        batch_size: images per batch.
        shuffle: reshuffle every epoch (seeded by `seed`).
        workers: decoding processes or threads; 0 decodes in this process.
        seed: seeds the shuffle order.
        drop_last: drop a last, smaller batch.
        device: move batches there before normalising (e.g. "cuda").
        normalize: ImageNet-normalise images to float32 (False: uint8 RGB for a self-normalising model).
        backend: "process" (a torch DataLoader with worker processes) or "thread" (a decode thread pool in
            this process: faster on a small CPU, see benchmarks/loader_speed.py).
        rank: this process's rank when training data-parallel (each rank loads its own part).
        world_size: number of data-parallel processes.
    """
    torch = _torch()
    if backend not in ("process", "thread"):
        raise DatasetError(f"backend must be 'process' or 'thread', got {backend!r}")
    if batch_size < 1 or workers < 0:
        raise DatasetError(f"batch_size must be >= 1 and workers >= 0, got {batch_size}, {workers}")
    if not 0 <= rank < world_size:
        raise DatasetError(f"rank must be in [0, world_size), got {rank} of {world_size}")
    if backend == "thread":
        batches = ThreadBatches(dataset, batch_size, shuffle, workers, seed, drop_last, rank, world_size)
        return ShardLoader(batches, device, normalize, seed)
    generator = torch.Generator()
    generator.manual_seed(seed)
    sampler = None
    if world_size > 1:
        sampler = torch.utils.data.DistributedSampler(dataset, world_size, rank, shuffle=shuffle, seed=seed)
    loader = torch.utils.data.DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=shuffle and sampler is None,
        sampler=sampler,
        num_workers=workers,
        # Workers start anew each epoch so they see the epoch that seeds augmentation. They start from a fork
        # server, not by forking this process: a fork copies the locks other threads hold (rerun's runtime,
        # a video decoder, the GL driver), and a worker that needs one waits forever (it hung the tests).
        multiprocessing_context="forkserver" if workers > 0 else None,
        persistent_workers=False,
        generator=generator,
        drop_last=drop_last,
        collate_fn=_batched,
    )
    return ShardLoader(loader, device, normalize, seed)
