"""Reading .rrd files back in tests without a viewer: `rerun rrd verify` and rerun's RrdReader."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

from rerun.chunk import RrdReader

RERUN = Path(sys.executable).parent / "rerun"


def rows(path: Path) -> Counter[str]:
    rows: Counter[str] = Counter()
    for chunk in RrdReader(path).store().stream().to_chunks():
        rows[chunk.entity_path] += chunk.num_rows
    return rows


def verify(path: Path) -> None:
    verify = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def static_text(path: Path, entity: str) -> str:
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path == entity:
            value = chunk.to_record_batch().column("TextDocument:text").to_pylist()[0]
            return str(value[0] if isinstance(value, list) else value)
    raise AssertionError(f"no {entity} in {path}")


def components(path: Path, entity: str) -> dict[str, list[object]]:
    """The columns (`Archetype:component` -> rows) logged on one entity, chunks concatenated."""
    out: dict[str, list[object]] = {}
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            for name in batch.schema.names:
                if ":" in name:
                    out.setdefault(name, []).extend(batch.column(name).to_pylist())
    return out
