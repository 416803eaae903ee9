"""Extending a shard with more demonstrations or corrections (DAgger's aggregation: D <- D u D_i).

The new shard holds every row of the base shard, as it was (its split included), then the inputs' rows
after it on the demo clock, so the clock still counts human time: the base's minutes plus the new frames'.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pyarrow as pa

from ._write import SCHEMA, twist_stats
from .config import SliceConfig
from .shard import Shard, ShardManifest
from .task import entry_task, refuse_mixed

_GAP_NS = 1_000_000_000  # the new rows start this long after the base's last on the demo clock


def _with_origin(table: pa.Table) -> pa.Table:
    """A shard table in the current schema (shards written before the origin column hold demos only)."""
    if "origin" not in table.column_names:
        table = table.append_column("origin", pa.array(["demo"] * table.num_rows, pa.string()))
    return table.select(SCHEMA.names).cast(SCHEMA)


def extend_shard(config: SliceConfig, table: pa.Table, manifest: ShardManifest) -> tuple[pa.Table, ShardManifest]:
    """The base shard `config.extend` followed by `table` (the inputs' rows, as `_shard` made them)."""
    assert config.extend is not None
    base = Shard(config.extend)
    sources = manifest.sources
    assert manifest.task is not None and manifest.corrections is not None  # the slicer records both
    refuse_mixed(
        (f"shard {base.path}", base.task()),
        (sources[0]["path"] if sources else "the inputs", entry_task(manifest.task)),
        "a shard and inputs",
    )
    old = _with_origin(base.table())
    old_clock = old.column("demo_clock_ns").to_numpy()
    shift = (int(old_clock.max()) + _GAP_NS) if len(old_clock) else 0
    clock = table.column("demo_clock_ns").to_numpy() + shift
    table = table.set_column(table.schema.get_field_index("demo_clock_ns"), "demo_clock_ns", pa.array(clock))
    merged = pa.concat_tables([old, table.cast(SCHEMA)])
    mean, std = twist_stats(merged)
    b = base.meta
    new_minutes = manifest.recorded_seconds / 60.0
    corrections = b.corrections or {"frames": 0, "recorded_seconds": 0.0}
    split = np.array(merged.column("split").to_pylist())
    out = replace(
        manifest,
        name=config.name,
        demo_minutes=float(b.demo_minutes or 0.0) + new_minutes,
        frames=merged.num_rows,
        frames_train=int((split == "train").sum()),
        frames_val=int((split == "val").sum()),
        recorded_seconds=float(b.recorded_seconds or 0.0) + manifest.recorded_seconds,
        corrections={
            "frames": corrections["frames"] + manifest.corrections["frames"],
            "recorded_seconds": corrections["recorded_seconds"] + manifest.corrections["recorded_seconds"],
        },
        dropped={k: b.dropped.get(k, 0) + manifest.dropped.get(k, 0) for k in sorted({*b.dropped, *manifest.dropped})},
        twist={**manifest.twist, "mean": mean.tolist(), "std": std.tolist()},
        split={
            **manifest.split,
            "train_demos": b.split["train_demos"] + manifest.split["train_demos"],
            "val_demos": b.split["val_demos"] + manifest.split["val_demos"],
        },
        sources=b.sources + manifest.sources,
        extends={"name": base.name, "path": str(base.path), "manifest_sha256": base.manifest_sha256},
    )
    return merged, out
