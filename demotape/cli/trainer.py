"""`demotape train`, `demotape ensemble` and `demotape export`: the paper's ResNet fit on a shard, runs joined
into one policy, and exported for deployment."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demotape.trainer.config import BEST, INPUT_NORMS, PRECISIONS, STAGES, TARGET_SCALES, TrainConfig
from demotape.trainer.recipes import RECIPE_FIELDS, RECIPES

from ._fields import Flag, add_flags, values

TRAIN = (
    Flag("shard", "shard", metavar="SHARD_DIR"),
    Flag("out_dir", "--out", metavar="RUN_DIR"),
    # unset: `--preset` fills what is not given (a flag given explicitly wins)
    Flag("epochs", unset=True),
    Flag("batch_size", unset=True),
    Flag("lr", unset=True),
    Flag("image_size", unset=True),
    Flag("arch", choices=tuple(STAGES)),
    Flag("pretrained", metavar="PATH"),
    Flag("init_from", metavar="CHECKPOINT"),
    Flag("device", choices=("auto", "cpu", "cuda")),
    Flag("seed"),
    Flag("reduce_channels", metavar="C"),
    Flag("hidden", metavar="H"),
    Flag("base_width", metavar="W", unset=True),
    Flag("output_stride", choices=(16, 32), unset=True),
    Flag("input_norm", choices=INPUT_NORMS, unset=True),
    Flag("precision", choices=PRECISIONS, unset=True),
    Flag("target_scale", choices=TARGET_SCALES, unset=True),
    Flag("rotate90", unset=True),
    Flag("mirror", unset=True),
    Flag("channel_shuffle", unset=True),
    Flag("down_input", unset=True),
    Flag("down_linear", unset=True),
    Flag("down_quadratic", unset=True),
    Flag("augment"),
    Flag("correction_weight", metavar="W"),
    Flag("cache_images", unset=True),
    Flag("workers"),
    Flag("resume"),
    Flag("force"),
)


def register(sub: Any) -> None:
    """Adds the trainer room's commands."""
    p = sub.add_parser(
        "train",
        help="train the paper's ResNet twist regressor on a shard",
        description="Fits TwistNet (a ResNet trunk without pooling and classifier, a 1x1 reduction, new fully "
        "connected layers, 6 outputs: the end-effector twist) on a shard's training split, validating on its "
        "held-out demos each epoch. Writes RUN_DIR/metrics.csv, loss_curve.png, model.pt (best by validation "
        "loss) and last.pt (for --resume). Under torchrun (WORLD_SIZE > 1) it trains data-parallel.",
    )
    p.add_argument(
        "--preset",
        choices=tuple(RECIPES),
        help="start from a recipe's settings (demotape.trainer.recipes; fast: 96 px, half-width ResNet-18 with "
        "layer4 dilated, bf16, quarter turns, group scales, 20 epochs; chunk: the fast trunk in the chunk policy, "
        "every camera, the state and the wrench in, the next 20 actions out; paper: 224 px ResNet-18, 30 epochs), "
        "images "
        "cached; the shard's task [recipe] applies over it (docs/tasks.md) and any flag given explicitly wins "
        "(default: none, TrainConfig's defaults)",
    )
    add_flags(p, TrainConfig, TRAIN)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)

    p = sub.add_parser(
        "ensemble",
        help="join training runs of one recipe on one shard into one policy (their mean twist)",
        description="Writes one checkpoint holding the members' weights (without their optimizer state): "
        "deploy, replay, view and export read it as they read a run's model.pt, and its twist is the mean of "
        "the members'. Members must share the architecture, the shard (its manifest) and the task; train them "
        "with different --seed values (`experiment --set members=2` does this per training seed).",
    )
    p.add_argument(
        "members", type=Path, nargs="+", metavar="RUN_DIR/last.pt", help="two or more runs' model.pt or last.pt"
    )
    p.add_argument("--out", type=Path, required=True, metavar="ENSEMBLE.pt", help="the ensemble checkpoint to write")
    p.add_argument("--force", action="store_true", help="overwrite the output")
    p.set_defaults(func=_ensemble)

    p = sub.add_parser(
        "export",
        help="export a trained policy to ONNX or TorchScript",
        description="Exports RUN_DIR/model.pt with the twist de-normalisation built in: input `image` "
        "(Bx3xSxS float32, ImageNet-normalised RGB), output `twist` (Bx6, m/s and rad/s). The export is run on "
        "random inputs and must match the torch model within 1e-4, or nothing is written.",
    )
    p.add_argument("checkpoint", type=Path, metavar=f"RUN_DIR/{BEST}")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--onnx", type=Path, metavar="OUT.onnx")
    target.add_argument("--torchscript", type=Path, metavar="OUT.pt")
    p.add_argument("--force", action="store_true", help="overwrite the output")
    p.set_defaults(func=_export)


def train_settings(args: argparse.Namespace, say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The recipe's TrainConfig fields: a flag given wins, then the shard's task `[recipe]` (docs/tasks.md: how
    the task is taught, as `experiment` applies it), then the --preset's value (and what none sets is
    TrainConfig's default); with a preset, `from_recipe` names the fields it and the task chose (the trainer
    may adapt those to the shard's task, never a flag given). `say` hears which task fields were taken."""
    preset = RECIPES[args.preset].settings() if args.preset else {}
    if preset:
        task, recipe, members = _shard_recipe(args.shard)
        if recipe and say is not None:
            shown = ", ".join(f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in recipe.items())
            say(f"task {task}'s [recipe] over the {args.preset} preset: {shown}")
        if members > 1 and say is not None:
            say(
                f"task {task} is taught with {members} runs per policy (recipe.members): this trains one; train "
                f"the others with other --seed values and join them with demotape ensemble"
            )
        preset = {**preset, **recipe}
    given = {f.field: getattr(args, f.field) for f in TRAIN if f.unset and getattr(args, f.field) is not None}
    chosen = {"from_recipe": tuple(k for k in preset if k not in given)} if preset else {}
    return {**preset, **given, **chosen}


def _shard_recipe(shard: Path) -> tuple[str, dict[str, Any], int]:
    """The shard's task's name, the trainer fields of its `[recipe]` (the study's own, `fps` and the like, do
    not train) and its runs per policy (`members`); none where the shard cannot be read: `train` then says why."""
    from demotape.dataset import DatasetError, Shard

    try:
        task = Shard(shard).task()
    except DatasetError:
        return "", {}, 1
    recipe = task.recipe or {}
    members = recipe.get("members", 1)
    trained = {k: v for k, v in recipe.items() if k in RECIPE_FIELDS}
    return task.name, trained, members if isinstance(members, int) else 1


def _train(args: argparse.Namespace) -> int:
    from demotape._console import stage_progress
    from demotape.trainer import train

    def say(line: str) -> None:
        print(line, file=sys.stderr)

    config = TrainConfig(**{**values(args, TrainConfig, skip_unset=True), **train_settings(args, say)})
    with stage_progress(enabled=not args.quiet) as update:
        result = train(config, progress=update, say=say)
    if result.metrics:
        last = result.metrics[-1]
        print(
            f"epoch {last['epoch']}: train loss {last['train_loss']:.4f}, val loss {last['val_loss']:.4f}; "
            f"best epoch {result.best_epoch} (val loss {result.best_val_loss:.4f})",
            file=sys.stderr,
        )
    print(result.run_dir / BEST)
    return 0


def _ensemble(args: argparse.Namespace) -> int:
    from demotape.trainer import make_ensemble

    out = make_ensemble(args.members, args.out, force=args.force)
    print(f"{len(args.members)} members joined: the policy's twist is their mean", file=sys.stderr)
    print(out)
    return 0


def _export(args: argparse.Namespace) -> int:
    from demotape.trainer import export_onnx, export_torchscript

    if args.onnx is not None:
        report = export_onnx(args.checkpoint, args.onnx, force=args.force)
    else:
        report = export_torchscript(args.checkpoint, args.torchscript, force=args.force)
    print(f"{report.format}: max |export - torch| = {report.max_abs_diff:.2e}", file=sys.stderr)
    print(report.path)
    return 0
