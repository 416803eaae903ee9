"""Writing a shard: Parquet files (JPEG bytes untouched, float32 twists) and manifest.json, atomically.

The rows come from a `RowSource` a range at a time (the slicer's rows read their images from the spill as they
are written), so writing a shard holds one chunk of its images, not all of them; a chunk is a whole number of
row groups, so the files are byte for byte what writing the whole table at once gives.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt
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
ROW_GROUP = 512
_CHUNK_ROWS = 4 * ROW_GROUP  # rows built and written at a time: a whole number of row groups


class RowSource(Protocol):
    """A shard's rows, a range at a time."""

    @property
    def schema(self) -> pa.Schema: ...

    @property
    def num_rows(self) -> int: ...

    def byte_sizes(self) -> npt.NDArray[np.int64]:
        """Per row, the bytes of its images."""
        ...

    def table(self, a: int, b: int) -> pa.Table:
        """Rows [a, b) as a table of `schema`."""
        ...


class TableRows:
    """A whole table as a `RowSource`."""

    def __init__(self, table: pa.Table) -> None:
        self._table = table
        self.schema = table.schema

    @property
    def num_rows(self) -> int:
        return int(self._table.num_rows)

    def byte_sizes(self) -> npt.NDArray[np.int64]:
        total = np.zeros(self.num_rows, dtype=np.int64)
        for f in self.schema:
            if f.type == pa.binary():
                total += pc.binary_length(self._table.column(f.name)).to_numpy(zero_copy_only=False).astype(np.int64)
        return total

    def table(self, a: int, b: int) -> pa.Table:
        return self._table.slice(a, b - a)


def _compression(schema: pa.Schema) -> dict[str, str]:
    # JPEG does not compress further; everything else is small and compresses well.
    return {f.name: ("NONE" if f.type == pa.binary() else "ZSTD") for f in schema}


def _file_slices(sizes: npt.NDArray[np.int64]) -> list[tuple[int, int]]:
    """Row ranges whose files stay under MAX_FILE_BYTES (images dominate; 64 bytes a row for the rest)."""
    sizes = sizes + 64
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


def _write_part(path: Path, rows: RowSource, a: int, b: int) -> None:
    """Rows [a, b) as one Parquet file, built and written a chunk at a time."""
    with pq.ParquetWriter(path, rows.schema, compression=_compression(rows.schema)) as writer:
        for start in range(a, b, _CHUNK_ROWS) or (a,):  # an empty part still has its one (empty) row group
            writer.write_table(rows.table(start, min(start + _CHUNK_ROWS, b)), row_group_size=ROW_GROUP)


def write_shard(final: Path, table: pa.Table | RowSource, manifest: ShardManifest, force: bool) -> None:
    """Writes the rows (a table, or a `RowSource` read a chunk at a time) and `manifest` (with the files it is
    written to) into a temporary sibling of `final`, fsyncs, and renames it into place.

    A shard directory therefore appears complete or not at all; an existing one is replaced only with
    `force` (after the new one is complete).
    """
    if final.exists() and not force:
        raise DatasetError(f"{final} exists; pass --force to replace it")
    rows = TableRows(table) if isinstance(table, pa.Table) else table
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    try:
        files = []
        for k, (a, b) in enumerate(_file_slices(rows.byte_sizes())):
            name = f"part-{k:05d}.parquet"
            _write_part(tmp / name, rows, a, b)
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
