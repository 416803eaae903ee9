"""Checkpoints: `model.pt` (best by validation loss) and `last.pt` (for --resume), written atomically; and
ensembles of them (`ensemble.py`), a checkpoint of its own kind."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from .errors import TrainerError

if TYPE_CHECKING:
    from demotape.dataset import Shard

FORMAT_VERSION = 1
KIND = "demotape.policy"
ENSEMBLE_KIND = "demotape.policy-ensemble"  # {"members": [a run's checkpoint without its resume state], "sources"}
READABLE_VERSIONS = (1,)


def save(path: Path, payload: dict[str, Any], kind: str = KIND) -> None:
    """torch.save to `path.tmp`, fsync, rename: a checkpoint is complete or absent, never half written."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save({"format_version": FORMAT_VERSION, "kind": kind, **payload}, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def check_output(out: str | Path, force: bool) -> Path:
    """Refuses an output that exists (without force), is a directory or has no directory, before any work."""
    out = Path(out)
    if out.exists() and not force:
        raise TrainerError(f"{out} exists; pass --force to overwrite it")
    if out.is_dir():
        raise TrainerError(f"{out} is a directory; give a file name")
    if not out.parent.is_dir():
        raise TrainerError(f"cannot write {out}: {out.parent} is not a directory")
    return out


def load(path: str | Path, kinds: tuple[str, ...] = (KIND,)) -> dict[str, Any]:
    """Reads a demotape checkpoint (weights only: no code runs on load) of one of `kinds`: a training run's
    (`KIND`) by default, where a warm start or a resume needs one run's weights.

    Raises:
        TrainerError: missing, corrupt, not a demotape checkpoint, another kind, or an unreadable format version.
    """
    path = Path(path)
    if not path.is_file():
        raise TrainerError(f"no such checkpoint: {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt or foreign file
        detail = (str(err).splitlines() or [type(err).__name__])[0]
        raise TrainerError(f"{path} is not a readable checkpoint (corrupt, truncated, not torch): {detail}") from None
    kind = data.get("kind") if isinstance(data, dict) else None
    if kind == ENSEMBLE_KIND and kind not in kinds:
        raise TrainerError(f"{path} is a policy ensemble (demotape ensemble): give one of its members' checkpoints")
    if kind not in kinds:
        raise TrainerError(f"{path} is not a demotape policy checkpoint")
    if data.get("format_version") not in READABLE_VERSIONS:
        raise TrainerError(
            f"{path} has format_version {data.get('format_version')!r}; this demotape reads {READABLE_VERSIONS}"
        )
    return data


def shard_record(shard: Shard) -> dict[str, str]:
    """What a checkpoint keeps of the `demotape.dataset.Shard` it was trained on."""
    return {
        "path": str(shard.path),
        "name": shard.name,
        "manifest_sha256": shard.manifest_sha256,
        "content_sha256": shard.content_sha256,
    }


def shard_key(mine: dict[str, Any] | None, theirs: dict[str, Any] | None) -> tuple[Any, Any]:
    """Two shard records' identities, to compare: their `content_sha256` where both have one (a re-slice of
    the same rows keeps it), else their `manifest_sha256` (checkpoints before content_sha256 have only this)."""
    mine, theirs = mine or {}, theirs or {}
    key = "content_sha256" if mine.get("content_sha256") and theirs.get("content_sha256") else "manifest_sha256"
    return mine.get(key), theirs.get(key)


def load_pretrained(path: str | Path) -> dict[str, Any]:
    """A torchvision ResNet state dict from a .pth/.pt or .safetensors file."""
    path = Path(path)
    if not path.is_file():
        raise TrainerError(f"no such weights file: {path}")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path))
        else:
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # corrupt files raise assorted types
        raise TrainerError(f"cannot read weights {path}: {str(err).splitlines()[0]}") from None
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise TrainerError(f"{path} does not hold a state dict of tensors")
    return {k.removeprefix("module."): v for k, v in state.items()}
