"""A run directory's files: checked before training, created once the inputs read, the metrics and loss curve
rewritten after every epoch (each atomically: a killed run leaves the last complete one)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from .config import BEST, CURVE, LAST, METRICS, TrainConfig
from .errors import TrainerError


def check_run_dir(config: TrainConfig) -> None:
    """Refuses a directory that holds a run unless resumed or forced, and a path that cannot be a directory."""
    out = config.out_dir
    has_run = (out / LAST).exists() or (out / BEST).exists()
    if config.resume and not (out / LAST).exists():
        raise TrainerError(f"--resume: {out / LAST} does not exist")
    if has_run and not (config.resume or config.force):
        raise TrainerError(f"{out} holds a run; pass --resume to continue it or --force to start over")
    existing = next(p for p in (out, *out.absolute().parents) if p.exists())
    if not existing.is_dir():
        raise TrainerError(f"cannot create {out}: {existing} is not a directory")


def prepare_run_dir(config: TrainConfig) -> None:
    """Creates the run directory (clearing an old run with force), once the inputs have proven readable."""
    out = config.out_dir
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise TrainerError(f"cannot create {out}: {err.strerror}") from None
    if config.force:
        for name in (BEST, LAST, METRICS, CURVE):
            (out / name).unlink(missing_ok=True)


def write_metrics(out: Path, rows: list[dict[str, float]]) -> None:
    """The metrics rows as CSV."""
    tmp = out / (METRICS + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, out / METRICS)


def plot_curve(out: Path, rows: list[dict[str, float]], loss: str | None = None) -> None:
    """The training and validation loss per epoch, as a PNG (`loss`: what it is, the regressor's MSE by default)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    epochs = [r["epoch"] for r in rows]
    ax.plot(epochs, [r["train_loss"] for r in rows], "o-", label="train")
    ax.plot(epochs, [r["val_loss"] for r in rows], "s-", label="validation")
    loss = (loss or "MSE (normalised twist)") + (" + gripper cross-entropy" if "val_gripper_bce" in rows[-1] else "")
    ax.set(xlabel="epoch", ylabel=loss, title=f"{out.name}: loss", yscale="log")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / (CURVE + ".tmp.png"))
    plt.close(fig)
    os.replace(out / (CURVE + ".tmp.png"), out / CURVE)
