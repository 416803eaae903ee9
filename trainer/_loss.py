"""What a run minimises and reports (docs/trainer.md, "The gripper"): the normalised twist's MSE and, on a shard
with a gripper, the binary cross-entropy of the gripper command's logit beside it.

The gripper's label is the recorded /gripper/command (0 open .. 1 closed): the teacher commands it open or
closed, so it is a class, and the policy's command is the probability of closed (a sigmoid of the 7th output).
A cross-entropy keeps its gradient where the logit is confidently wrong, where an MSE on a sigmoid fades, and
the sigmoid keeps the command in [0, 1] by construction. At chance it is ln 2 = 0.69, the size of a fresh net's
normalised twist MSE (about 1 per component), so the two are summed with weight `GRIPPER_WEIGHT` = 1.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from demotape.dataset import GRIPPER_COLUMN, Shard

GRIPPER_WEIGHT = 1.0  # the gripper's cross-entropy against the twist's MSE in the loss


def shard_has_gripper(shard: Shard) -> bool:
    """Whether `shard` has a `gripper` column holding a value: a run on it gets the gripper output."""
    if GRIPPER_COLUMN not in shard.table_columns():
        return False
    values = shard.table([GRIPPER_COLUMN]).column(GRIPPER_COLUMN).to_numpy(zero_copy_only=False)
    return bool(np.isfinite(np.asarray(values, dtype=np.float64)).any())


def action_loss(pred: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """A batch's loss: the normalised twist's MSE (the mean over its 6 components), plus, where the targets
    carry a 7th (the gripper label), `GRIPPER_WEIGHT` times the cross-entropy of the 7th output as a logit."""
    if targets.shape[1] == 6:
        return nn.functional.mse_loss(pred, targets)
    twist = nn.functional.mse_loss(pred[:, :6], targets[:, :6])
    return twist + GRIPPER_WEIGHT * nn.functional.binary_cross_entropy_with_logits(pred[:, 6], targets[:, 6])


def forward(model: nn.Module, inputs: Any) -> torch.Tensor:
    """The model on a batch's input: images, or (images, downs) for a model that takes which way is down."""
    return model(*inputs) if isinstance(inputs, tuple) else model(inputs)


class _GripperScore:
    """The gripper's validation sums: cross-entropy, and rows whose command falls on the label's side of 0.5."""

    def __init__(self) -> None:
        self.bce, self.correct, self.seen = 0.0, 0, False

    def add(self, logits: torch.Tensor, labels: torch.Tensor) -> None:
        self.bce += float(nn.functional.binary_cross_entropy_with_logits(logits, labels, reduction="sum"))
        self.correct += int(((logits > 0) == (labels > 0.5)).sum())
        self.seen = True

    def row(self, count: int) -> dict[str, float]:
        """The metrics row's gripper columns (none for a run without a gripper)."""
        if not self.seen:
            return {}
        return {"val_gripper_bce": self.bce / count, "val_gripper_accuracy": self.correct / count}


def evaluate(
    model: nn.Module, loader: Any, std: torch.Tensor, precision: Any
) -> tuple[float, list[float], dict[str, float]]:
    """Over a loader: the loss as `action_loss` sums it (mean over rows), the twist's per-axis MAE in physical
    units, and, with a gripper, the gripper's mean cross-entropy and accuracy (`val_gripper_bce`,
    `val_gripper_accuracy`: the command on the label's side of 0.5)."""
    model.eval()
    total, count = 0.0, 0
    abs_err = torch.zeros(6)
    grip = _GripperScore()
    with torch.inference_mode():
        for inputs, targets in loader:
            with precision:
                pred = forward(model, inputs).float()
            if targets.shape[1] > 6:
                grip.add(pred[:, 6], targets[:, 6])
                pred, targets = pred[:, :6], targets[:, :6]
            total += float(nn.functional.mse_loss(pred, targets, reduction="sum")) / 6
            abs_err += ((pred - targets).abs() * std.to(pred.device)).sum(dim=0).cpu()
            count += len(targets)
    if count == 0:
        return float("nan"), [float("nan")] * 6, {}
    return total / count + GRIPPER_WEIGHT * grip.bce / count, (abs_err / count).tolist(), grip.row(count)
