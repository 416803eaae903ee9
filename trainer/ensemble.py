"""Policy ensembles: several training runs of one recipe on one shard, deployed as one policy whose twist is the
mean of theirs.

Runs that differ only in their seed fail in different places (docs/results/varied: the cup-varied policies'
failures under the condition set are mostly one seed's); the mean twist of two of them steers where either
alone might go to a distractor. An ensemble is one file (`make_ensemble`), a checkpoint of kind
`ENSEMBLE_KIND` holding each member's checkpoint without its optimizer state, so it travels, deploys,
replays and exports like a run's `model.pt` (`Policy.load` reads both).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import checkpoint
from .config import ModelConfig
from .errors import TrainerError

# What a member keeps of its run's checkpoint: the weights and what they need to run (not the optimizer,
# scheduler and rng state a resume needs).
_RESUME_ONLY = ("optimizer", "scheduler", "torch_rng", "metrics", "best_val_loss", "best_epoch")
_FILE_KEYS = ("format_version", "kind")


def make_ensemble(members: Sequence[str | Path], out: str | Path, force: bool = False) -> Path:
    """Writes the checkpoints `members` (each a run's model.pt or last.pt) as one ensemble checkpoint `out`.

    Args:
        members: two or more checkpoints of one architecture, trained on one shard (the same rows, split and
            statistics: `checkpoint.shard_key`) for one task.
        out: the ensemble checkpoint to write (atomically).
        force: overwrite `out` where it exists.

    Returns:
        `out`.

    Raises:
        TrainerError: fewer than two members, a member that is not a run's checkpoint (an ensemble included),
            members that differ in architecture, shard or task, or `out` exists without `force` (or is a directory).
    """
    if len(members) < 2:
        raise TrainerError(f"an ensemble needs at least 2 member checkpoints, got {len(members)}")
    out = checkpoint.check_output(out, force)
    loaded = [checkpoint.load(path) for path in members]
    chunked = [str(path) for path, data in zip(members, loaded, strict=True) if data.get("policy") == "chunk"]
    if chunked:
        raise TrainerError(f"{chunked[0]} is a chunk policy: an ensemble joins regressor runs only (so far)")
    first = loaded[0]
    for path, data in zip(members[1:], loaded[1:], strict=True):
        for what, mine, theirs in _shared(data, first):
            if mine != theirs:
                raise TrainerError(
                    f"{path} differs from {members[0]} in its {what} ({_difference(mine, theirs)}): an "
                    "ensemble's members are runs of one recipe on one shard"
                )
    kept = [{k: v for k, v in data.items() if k not in _RESUME_ONLY + _FILE_KEYS} for data in loaded]
    checkpoint.save(out, {"members": kept, "sources": [str(p) for p in members]}, kind=checkpoint.ENSEMBLE_KIND)
    return out


def _shared(data: dict[str, Any], first: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """What two members must share, as (what, this member's, the first's): the architecture dict, the shard's
    identity (`checkpoint.shard_key`), the task's identity."""
    return [
        ("architecture", _model(data), _model(first)),
        ("shard", *checkpoint.shard_key(data.get("shard"), first.get("shard"))),
        ("task", _task(data), _task(first)),
    ]


def _model(data: dict[str, Any]) -> Any:
    value = data.get("model")
    if isinstance(value, dict):
        try:
            return ModelConfig(**value).to_dict()  # fields a checkpoint predates at their defaults
        except (TypeError, TrainerError):
            return value
    return value


def _task(data: dict[str, Any]) -> Any:
    value = data.get("task")
    if isinstance(value, dict):
        return (value.get("name"), value.get("digest"))  # not its source: one spec may sit in two places
    return value


def _difference(mine: Any, theirs: Any) -> str:
    """`mine` against `theirs`, field by field where both are dicts."""
    if isinstance(mine, dict) and isinstance(theirs, dict):
        keys = sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))
        return ", ".join(f"{k} {mine.get(k)!r} vs {theirs.get(k)!r}" for k in keys)
    return f"{mine!r} vs {theirs!r}"


def member_info(data: dict[str, Any]) -> list[dict[str, Any]]:
    """An ensemble checkpoint's members as its metadata lists them: source path, seed, epoch, val_loss."""
    sources = data.get("sources") or [None] * len(data["members"])
    return [
        {
            "source": source,
            "seed": (member.get("train") or {}).get("seed"),
            "epoch": member.get("epoch"),
            "val_loss": member.get("val_loss"),
        }
        for source, member in zip(sources, data["members"], strict=False)
    ]
