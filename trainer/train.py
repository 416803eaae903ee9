"""`demotape train`: fit the paper's TwistNet on a shard (with a gripper output where the shard has a gripper), or
the chunk policy (`TrainConfig.policy = "chunk"`, `_chunk_train.py`); seeded, resumable, data-parallel under
torchrun."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from demotape._version import __version__
from demotape.dataset import ChunkDataset, DatasetError, Shard, ShardDataset, make_loader
from demotape.robot import TWIST_AXES

from . import checkpoint
from ._chunk_loss import chunk_loss, evaluate_chunks
from ._chunk_train import chunk_data, chunk_record
from ._loss import action_loss, evaluate, forward, shard_has_gripper
from ._run_dir import check_run_dir, plot_curve, prepare_run_dir, write_metrics
from .adapt import adapt_to_task
from .chunk_model import ChunkNet
from .config import BEST, LAST, ChunkModelConfig, ModelConfig, TrainConfig
from .errors import TrainerError
from .model import TwistNet
from .resnet import load_torchvision_weights


class TrainResult(NamedTuple):
    """What a run produced."""

    run_dir: Path
    epochs: int
    best_epoch: int
    best_val_loss: float
    metrics: list[dict[str, float]]


class _Dist(NamedTuple):
    rank: int
    world: int


def _dist_setup(device: torch.device) -> _Dist:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return _Dist(0, 1)
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return _Dist(dist.get_rank(), dist.get_world_size())


def _device(name: str) -> torch.device:
    if name == "cuda" and not torch.cuda.is_available():
        raise TrainerError("--device cuda, but no CUDA device is available")
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and "LOCAL_RANK" in os.environ:
        return torch.device("cuda", int(os.environ["LOCAL_RANK"]))
    return torch.device(name)


def _filled(model: Any) -> Any:
    """A checkpoint's model dict with the fields it predates at their defaults (input_norm came later)."""
    try:
        return ModelConfig(**model).to_dict()
    except (TypeError, TrainerError):
        return model


def _build_model(
    config: TrainConfig, architecture: ModelConfig | ChunkModelConfig, say: Callable[[str], None]
) -> TwistNet | ChunkNet:
    model = ChunkNet(architecture) if isinstance(architecture, ChunkModelConfig) else TwistNet(architecture)
    if config.init_from is not None:
        state = checkpoint.load(config.init_from)
        if _filled(state.get("model")) != architecture.to_dict():
            raise TrainerError(
                f"--init-from {config.init_from}: its model ({state.get('model')}) is not the one this run trains "
                f"({architecture.to_dict()}); a warm start needs the same architecture and image size"
            )
        model.load_state_dict(state["state_dict"])
        say(f"starting from {config.init_from} (epoch {state.get('epoch')} of its run)")
        return model
    if config.pretrained is None:
        say("training from scratch: no --pretrained ImageNet weights given")
        return model
    try:
        weights = checkpoint.load_pretrained(config.pretrained)
        trunks = model.trunks if isinstance(model, ChunkNet) else [model.trunk]
        for trunk in trunks:  # every camera's trunk, where each has its own
            loaded = load_torchvision_weights(trunk, weights)  # type: ignore[arg-type]  # ModuleList items: ResNet
    except ValueError as err:
        raise TrainerError(f"{config.pretrained}: {err}") from None
    say(f"loaded {len(loaded)} trunk tensors from {config.pretrained}; new layers start random")
    return model


def _fit_down_twist(model: TwistNet, train_ds: ShardDataset, say: Callable[[str], None]) -> None:
    """Starts the down input's linear path (`ModelConfig.down_linear`) at the least-squares fit of the
    normalised twist on the down path's inputs (`TwistNet.down_path_inputs`) over the training split's
    views, and says how much of each component the fit explains (R^2; 0 where a component never varies).
    Grown from zero the path cannot reach such a fit: its gain on cup-varied is 6.5 normalised units per unit
    of down, and AdamW moves a weight about `lr` a step, 1.6 over a 20-epoch study (measured from zero: 0.35)."""
    downs, targets = train_ds.down_pairs()
    downs = model.down_path_inputs(torch.from_numpy(downs)).numpy()
    design = np.concatenate([downs, np.ones((len(downs), 1))], axis=1)
    # Singular values under 1e-3 of the largest count as none: for unit vectors x^2 + y^2 + z^2 = 1, and near
    # straight down z is nearly 1 - (x^2 + y^2) / 2, so the products' fit is otherwise all cancelling gains of
    # 1e5 (the cup's); the linear fit's least is 2% of its largest, so it stays the plain least squares.
    fit, *_ = np.linalg.lstsq(design, targets.astype(np.float64), rcond=1e-3)
    residual = ((design @ fit - targets) ** 2).sum(axis=0)
    spread = ((targets - targets.mean(axis=0)) ** 2).sum(axis=0)
    explained = np.divide(spread - residual, spread, out=np.zeros(6), where=spread > 0)
    with torch.no_grad():
        model.down_twist.weight.copy_(torch.from_numpy(fit[:-1].T.astype(np.float32)))
        model.down_twist.bias.copy_(torch.from_numpy(fit[-1].astype(np.float32)))
    shown = ", ".join(f"{axis} {r2:.2f}" for axis, r2 in zip(TWIST_AXES, explained, strict=True))
    terms = "which way is down and its products" if model.config.down_quadratic else "which way is down"
    say(f"down_linear starts at the twist's least-squares fit on {terms}: R^2 {shown}")


def target_scale(std: list[float], how: str) -> list[float]:
    """The 6 scales a run divides its targets by (see TrainConfig.target_scale)."""
    if how == "axis":
        return [float(v) for v in std]
    lin, ang = (math.sqrt(sum(v * v for v in part) / 3) for part in (std[:3], std[3:]))
    return [lin] * 3 + [ang] * 3


def native_bf16(device: torch.device) -> bool:
    """Whether `device` runs bf16 in hardware: a GPU with bf16, or a CPU with AMX or AVX512-BF16. Elsewhere
    torch emulates it, about 10x slower than fp32 (measured on an AVX2-only CPU)."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())


def resolve_precision(config: TrainConfig, device: torch.device, say: Callable[[str], None]) -> str:
    """The precision a run trains in: "auto" is bf16 where the device runs it natively, else fp32; an
    explicit bf16 on a device that emulates it is kept, with a warning."""
    native = native_bf16(device)
    if config.precision == "auto":
        return "bf16" if native else "fp32"
    if config.precision == "bf16" and not native:
        say(f"warning: bf16 on this {device.type} is emulated (no AMX or AVX512-BF16), about 10x slower than fp32; "
            "--precision auto picks fp32 here")  # fmt: skip
    return config.precision


def _autocast(config: TrainConfig, device: torch.device) -> Any:
    """The forward pass's precision context."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.precision == "bf16")


def _unwrap(model: nn.Module) -> nn.Module:
    """The model inside DistributedDataParallel: rank 0 alone evaluates and saves it, and the wrapper's
    forward would wait for the other ranks to join a buffer broadcast."""
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


class _Data(NamedTuple):
    """The shard a run trains on, read and adapted to its task."""

    config: TrainConfig  # adapted to the shard's task
    adapted: dict[str, str]
    shard: Shard
    scale: list[float]  # the twist's normalisation per axis
    train: ShardDataset | ChunkDataset
    val: ShardDataset | ChunkDataset
    architecture: ModelConfig | ChunkModelConfig  # the config's, with the gripper output where the shard has one
    loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] = action_loss
    evaluate: Callable[..., tuple[float, list[float], dict[str, float]]] = evaluate
    record: dict[str, Any] | None = None  # what the checkpoint keeps besides (the chunk policy's family, inputs)


def _payload(config: TrainConfig, data: _Data, model: nn.Module, epoch: int, val_loss: float) -> dict[str, Any]:
    raw = _unwrap(model)
    return {
        "demotape_version": __version__,
        "model": data.architecture.to_dict(),
        "train": config.to_dict(),
        "image_size": config.image_size,
        "twist_mean": data.shard.meta.twist["mean"],  # as stored: the checkpoint keeps the list
        "twist_std": data.scale,
        "shard": checkpoint.shard_record(data.shard),
        "task": data.shard.task_entry,
        "adapted": data.adapted,
        "epoch": epoch,
        "val_loss": val_loss,
        **(data.record or {}),
        "state_dict": {k: v.detach().cpu() for k, v in raw.state_dict().items()},
    }


def _load_data(config: TrainConfig, say: Callable[[str], None]) -> _Data:
    """Reads the shard, adapts the recipe to its task and builds both splits' datasets."""
    try:
        shard = Shard(config.shard, verify=True)
        task = shard.task()
    except DatasetError as err:
        raise TrainerError(str(err)) from err
    if config.policy == "chunk":
        return _chunk_data(config, shard, say)
    config, adapted = adapt_to_task(config, task, say)
    try:
        gripper = shard_has_gripper(shard)
        augment = _augment() if config.augment else None
        scale = target_scale(list(shard.meta.twist_std), config.target_scale)
        train_ds = ShardDataset(
            shard,
            "train",
            config.image_size,
            augment,
            config.seed,
            cache=config.cache_images,
            twist_std=scale,
            rotate90=config.rotate90,
            correction_weight=config.correction_weight,
            mirror=config.mirror,
            channel_shuffle=config.channel_shuffle,
            down=config.down_input,
            gripper=gripper,
        )
        val_ds = ShardDataset(
            shard,
            "val",
            config.image_size,
            cache=config.cache_images,
            twist_std=scale,
            down=config.down_input,
            gripper=gripper,
        )
    except DatasetError as err:
        raise TrainerError(str(err)) from err
    if len(train_ds) == 0:
        raise TrainerError(f"{shard.path} has no training rows")
    if len(val_ds) == 0:
        say(f"{shard.name} has no validation demos: best model chosen by training loss")
    if gripper:
        say(f"{shard.name} has a gripper: the model gets a 7th output, the gripper command (cross-entropy)")
    return _Data(config, adapted, shard, scale, train_ds, val_ds, config.model_config(gripper))


def _chunk_data(config: TrainConfig, shard: Shard, say: Callable[[str], None]) -> _Data:
    """A chunk run's shard, read (`_chunk_train.chunk_data`)."""
    scale = target_scale(list(shard.meta.twist_std), config.target_scale)
    read = chunk_data(config, shard, scale, say)
    if len(read.train) == 0:
        raise TrainerError(f"{shard.path} has no training rows")
    if len(read.val) == 0:
        say(f"{shard.name} has no validation demos: best model chosen by training loss")
    record = chunk_record(read.train, read.architecture)
    return _Data(
        read.config,
        read.adapted,
        shard,
        scale,
        read.train,
        read.val,
        read.architecture,
        chunk_loss,
        evaluate_chunks,
        record,
    )


def _loaders(config: TrainConfig, data: _Data, device: torch.device, dist: _Dist) -> tuple[Any, Any]:
    """The training loader (shuffled, this rank's part) and the validation loader."""
    train_loader = make_loader(
        data.train,
        config.batch_size,
        shuffle=True,
        workers=config.workers,
        seed=config.seed,
        drop_last=len(data.train) > config.batch_size,
        device=device,
        backend="thread",
        rank=dist.rank,
        world_size=dist.world,
    )
    val_loader = make_loader(data.val, 64, shuffle=False, workers=config.workers, device=device, backend="thread")
    return train_loader, val_loader


def _placed_model(config: TrainConfig, data: _Data, device: torch.device, say: Callable[[str], None]) -> nn.Module:
    """The network built (or loaded) and, for a fresh down path, fitted, on its device in its memory layout."""
    net = _build_model(config, data.architecture, say)
    fresh = config.init_from is None and not config.resume
    if isinstance(net, ChunkNet) and isinstance(data.train, ChunkDataset) and fresh:
        d = data.train
        net.set_input_stats(d.state_mean, d.state_std, d.wrench_mean, d.wrench_std)
    if config.down_linear and fresh and isinstance(net, TwistNet) and isinstance(data.train, ShardDataset):
        _fit_down_twist(net, data.train, say)
    model: nn.Module = net.to(device)
    if config.precision == "bf16":
        # oneDNN's bf16 kernels (AMX on this class of CPU) run fastest on NHWC weights and activations.
        model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    return model


class _Progress:
    """The optimiser, its schedule and what the epochs so far measured: what a resumed run restores."""

    def __init__(self, config: TrainConfig, model: nn.Module) -> None:
        self.optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(self.optimizer, T_max=config.epochs)
        self.rows: list[dict[str, float]] = []
        self.best = (math.inf, 0)  # (validation loss, epoch)
        self.start_epoch = 1

    def restore(self, path: Path, model: nn.Module) -> None:
        """Continues from a run's last checkpoint: weights, optimiser, schedule, RNG and metrics."""
        state = checkpoint.load(path)
        model.load_state_dict(state["state_dict"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        torch.set_rng_state(state["torch_rng"])
        self.rows, self.best = state["metrics"], (state["best_val_loss"], state["best_epoch"])
        self.start_epoch = int(state["epoch"]) + 1


def _close_epoch(
    config: TrainConfig,
    data: _Data,
    run: _Progress,
    model: nn.Module,
    row: dict[str, float],
    val_loader: Any,
    device: torch.device,
    say: Callable[[str], None],
) -> None:
    """Rank 0 after an epoch: validates, keeps the best model, saves the last with what resuming needs, and
    writes the metrics and the loss curve."""
    epoch = int(row["epoch"])
    std = torch.tensor(data.scale, dtype=torch.float32)
    val_loss, mae, gripper = (
        data.evaluate(_unwrap(model), val_loader, std, _autocast(config, device))
        if len(data.val)
        else (row["train_loss"], [math.nan] * 6, {})
    )
    row.update(val_loss=val_loss, **{f"val_mae_{a}": m for a, m in zip(TWIST_AXES, mae, strict=True)}, **gripper)
    run.rows.append(row)
    if not math.isfinite(val_loss):
        say(f"epoch {epoch}: validation loss is {val_loss}: the model diverged (try a lower --lr)")
    elif val_loss < run.best[0]:
        run.best = (val_loss, epoch)
        checkpoint.save(config.out_dir / BEST, _payload(config, data, model, epoch, val_loss))
    last = _payload(config, data, model, epoch, val_loss)
    last.update(
        optimizer=run.optimizer.state_dict(),
        scheduler=run.scheduler.state_dict(),
        torch_rng=torch.get_rng_state(),
        metrics=run.rows,
        best_val_loss=run.best[0],
        best_epoch=run.best[1],
    )
    checkpoint.save(config.out_dir / LAST, last)
    write_metrics(config.out_dir, run.rows)
    plot_curve(config.out_dir, run.rows, "L1 (normalised twist chunk)" if config.policy == "chunk" else None)


def train(
    config: TrainConfig,
    progress: Callable[[str, int, int], None] | None = None,
    say: Callable[[str], None] = print,
) -> TrainResult:
    """Trains a TwistNet on `config.shard`; see TrainConfig. Returns the run's metrics.

    Raises:
        TrainerError: bad settings, an unreadable shard, checkpoint or weights file, or an explicitly asked
            setting the shard's task rules out (rotate90 where the goal fixes the yaw, mirror where it is not
            symmetric; see `adapt.py`).
    """
    device = _device(config.device)
    dist = _dist_setup(device)
    lead = say if dist.rank == 0 else lambda line: None  # what only rank 0 says
    # The run's checkpoint and metadata record the precision it trained in, never "auto".
    config = replace(config, precision=resolve_precision(config, device, lead))
    if dist.rank == 0:
        check_run_dir(config)
    torch.manual_seed(config.seed)
    data = _load_data(config, lead)
    config = data.config
    train_loader, val_loader = _loaders(config, data, device, dist)
    model = _placed_model(config, data, device, lead)
    if dist.rank == 0:
        prepare_run_dir(config)  # only now: a bad shard or weights file leaves no run directory behind
    run = _Progress(config, model)
    if config.resume:
        run.restore(config.out_dir / LAST, model)
        lead(f"resuming after epoch {run.start_epoch - 1} of {config.epochs}")
    if dist.world > 1:
        model = nn.parallel.DistributedDataParallel(model)
    for epoch in range(run.start_epoch, config.epochs + 1):
        row = _epoch(model, train_loader, run.optimizer, config, epoch, progress if dist.rank == 0 else None, data.loss)
        run.scheduler.step()
        if dist.rank == 0:
            _close_epoch(config, data, run, model, row, val_loader, device, say)
        if dist.world > 1:
            torch.distributed.barrier()
    if dist.rank == 0 and run.best[1] == 0:
        raise TrainerError("no epoch reached a finite validation loss: nothing saved as model.pt (try a lower --lr)")
    return TrainResult(config.out_dir, len(run.rows), run.best[1], run.best[0], run.rows)


def _augment() -> Any:
    from demotape.dataset import Augment

    return Augment()


def _epoch(
    model: nn.Module,
    loader: Any,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    epoch: int,
    progress: Callable[[str, int, int], None] | None,
    loss_of: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] = action_loss,
) -> dict[str, float]:
    """One pass over the training split; returns its metrics row (loss, timing, data wait share)."""
    model.train()
    loader.set_epoch(epoch)
    steps = len(loader) if config.max_steps is None else min(len(loader), config.max_steps)
    total = waited = 0.0
    start = tick = time.perf_counter()
    done = 0
    for step, (inputs, targets) in enumerate(loader, start=1):
        waited += time.perf_counter() - tick
        optimizer.zero_grad(set_to_none=True)
        with _autocast(config, targets.device):
            pred = forward(model, inputs)
        loss = loss_of(pred.float(), targets)
        loss.backward()
        optimizer.step()
        total += float(loss.detach()) * len(targets)
        done += len(targets)
        if progress is not None:
            progress(f"epoch {epoch}/{config.epochs}", step, steps)
        if step >= steps:
            break
        tick = time.perf_counter()
    seconds = time.perf_counter() - start
    return {
        "epoch": epoch,
        "train_loss": total / max(done, 1),
        "lr": optimizer.param_groups[0]["lr"],
        "epoch_seconds": seconds,
        "images": done,
        "data_wait_fraction": waited / seconds if seconds > 0 else 0.0,
    }
