"""Writing a shard: Parquet files (JPEG bytes untouched, float32 twists) and manifest.json, atomically."""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from demotape._io import publish_dir
from demotape.robot import TWIST_AXES

from .errors import DatasetError
from .shard import MANIFEST, ShardFile, ShardManifest

MAX_FILE_BYTES = 256 * 1024 * 1024
# The shard's twist columns are named after the twist's axes: renaming Twist's fields changes the format.
TWIST_COLUMNS = TWIST_AXES
POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")

SCHEMA = pa.schema(
    [
        pa.field("stamp_ns", pa.int64()),
        pa.field("demo_clock_ns", pa.int64()),
        pa.field("session_id", pa.string()),
        pa.field("demo_index", pa.int32()),
        pa.field("split", pa.string()),
        pa.field("origin", pa.string()),  # "demo" (teleop session) or "correction" (a takeover in deployment)
        pa.field("image", pa.binary()),
        *(pa.field(c, pa.float32()) for c in TWIST_COLUMNS),
        *(pa.field(f"pose_{c}", pa.float32()) for c in POSE_COLUMNS),
    ]
)
# JPEG does not compress further; everything else is small and compresses well.
_COMPRESSION = {name: ("NONE" if name == "image" else "ZSTD") for name in SCHEMA.names}


def _file_slices(table: pa.Table) -> list[tuple[int, int]]:
    """Row ranges whose files stay under MAX_FILE_BYTES (images dominate; 64 bytes a row for the rest)."""
    sizes = pc.binary_length(table.column("image")).to_numpy(zero_copy_only=False) + 64
    ranges, start, total = [], 0, 0
    for i, size in enumerate(sizes):
        if total + size > MAX_FILE_BYTES and i > start:
            ranges.append((start, i))
            start, total = i, 0
        total += int(size)
    ranges.append((start, len(sizes)))
    return ranges


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            h.update(block)
    return h.hexdigest()


def write_shard(final: Path, table: pa.Table, manifest: ShardManifest, force: bool) -> None:
    """Writes `table` and `manifest` (with the files it is written to) into a temporary sibling of `final`,
    fsyncs, and renames it into place.

    A shard directory therefore appears complete or not at all; an existing one is replaced only with
    `force` (after the new one is complete).
    """
    if final.exists() and not force:
        raise DatasetError(f"{final} exists; pass --force to replace it")
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    try:
        files = []
        for k, (a, b) in enumerate(_file_slices(table)):
            name = f"part-{k:05d}.parquet"
            pq.write_table(table.slice(a, b - a), tmp / name, compression=_COMPRESSION, row_group_size=512)
            size, digest = (tmp / name).stat().st_size, _sha256(tmp / name)
            files.append(ShardFile(name=name, rows=b - a, bytes=size, sha256=digest))
        stored = replace(manifest, files=tuple(files)).to_dict()
        (tmp / MANIFEST).write_text(json.dumps(stored, indent=2) + "\n")
        publish_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def remove_stale_temporaries(out_dir: Path) -> None:
    """Deletes temporaries a killed slice left (`.NAME-M.tmp-*`), which are never shards."""
    for stale in out_dir.glob(".*.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)


def twist_stats(table: pa.Table) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std of the twist columns over the train rows (all rows when none are train)."""
    train = np.array([x == "train" for x in table.column("split").to_pylist()], dtype=bool)
    twists = np.stack([table.column(c).to_numpy() for c in TWIST_COLUMNS], axis=1).astype(np.float64)
    fit = twists[train] if train.any() else twists
    mean = fit.mean(axis=0) if len(fit) else np.zeros(6)
    std = np.maximum(fit.std(axis=0), 1e-6) if len(fit) else np.ones(6)
    return mean, std
