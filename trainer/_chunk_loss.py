"""What a chunk policy's run minimises and reports (docs/trainer.md, "The chunk policy"): the L1 of the normalised
twist over each chunk's steps inside its demo and, on a shard with a gripper, the gripper command's binary
cross-entropy over the same steps.

L1 as ACT's: a chunk's later steps are less certain than its first, and an L1 fit follows their median where an
MSE is pulled by the odd demo that went another way. The targets' last channel is the mask (1 inside the demo,
0 past its end: `demotape.dataset.ChunkDataset`), and both terms are means over the steps it keeps, so a
chunk that ends early weighs by the steps it has. At chance the cross-entropy is ln 2 = 0.69, about a fresh
net's normalised twist L1 (0.8 per component), so they are summed with `GRIPPER_WEIGHT` = 1 as the regressor's.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from ._loss import GRIPPER_WEIGHT


class _Sums:
    """A chunk loss's parts, summed over the kept steps."""

    def __init__(self, pred: torch.Tensor, targets: torch.Tensor) -> None:
        mask = targets[..., -1]
        self.steps = mask.sum()
        self.abs = (pred[..., :6] - targets[..., :6]).abs() * mask.unsqueeze(-1)
        self.bce = None
        if pred.shape[-1] > 6:
            bce = nn.functional.binary_cross_entropy_with_logits(pred[..., 6], targets[..., 6], reduction="none")
            self.bce = (bce * mask).sum()
            self.correct = (((pred[..., 6] > 0) == (targets[..., 6] > 0.5)).float() * mask).sum()


def chunk_loss(pred: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """A batch's loss: B x K x A predictions against B x K x (A + 1) targets (the mask last): the normalised
    twist's L1 (the mean over the kept steps' 6 components), plus `GRIPPER_WEIGHT` times the gripper logit's
    cross-entropy over the kept steps where the actions have a 7th component."""
    sums = _Sums(pred, targets)
    steps = sums.steps.clamp_min(1.0)
    loss = sums.abs.sum() / (6 * steps)
    return loss if sums.bce is None else loss + GRIPPER_WEIGHT * sums.bce / steps


def evaluate_chunks(
    model: nn.Module, loader: Any, std: torch.Tensor, precision: Any
) -> tuple[float, list[float], dict[str, float]]:
    """Over a loader: the loss as `chunk_loss` takes it (over every kept step of the split), the twist's per-axis
    MAE in physical units of each chunk's first step (this tick's action, the regressor's `val_mae_*`), and, with
    a gripper, the gripper's cross-entropy and accuracy over the kept steps (`val_gripper_bce`,
    `val_gripper_accuracy`)."""
    model.eval()
    steps = abs_sum = bce = correct = 0.0
    first = torch.zeros(6)
    rows, gripper = 0, False
    with torch.inference_mode():
        for inputs, targets in loader:
            with precision:
                pred = model(*inputs).float()
            sums = _Sums(pred, targets)
            steps += float(sums.steps)
            abs_sum += float(sums.abs.sum())
            if sums.bce is not None:
                gripper, bce, correct = True, bce + float(sums.bce), correct + float(sums.correct)
            first += ((pred[:, 0, :6] - targets[:, 0, :6]).abs() * std.to(pred.device)).sum(dim=0).cpu()
            rows += len(targets)
    if rows == 0:
        return float("nan"), [float("nan")] * 6, {}
    loss = abs_sum / (6 * steps) + (GRIPPER_WEIGHT * bce / steps if gripper else 0.0)
    extra = {"val_gripper_bce": bce / steps, "val_gripper_accuracy": correct / steps} if gripper else {}
    return loss, (first / rows).tolist(), extra
