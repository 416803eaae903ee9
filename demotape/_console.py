"""Terminal output for the CLI: progress bars and the `info` tables (rich)."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

_err = Console(stderr=True)
# Piped output (files, grep, CI logs) gets a wide console so topic names are never cut.
_out = Console(width=None if sys.stdout.isatty() else 160)


@contextmanager
def progress_bar(
    label: str, unit: str, scale: float = 1.0, enabled: bool = True
) -> Iterator[Callable[[int, int], None]]:
    """A stderr progress bar; yields update(done, total), with counts shown times `scale` in `unit`."""
    if not enabled:
        yield lambda done, total: None
        return
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TaskProgressColumn(),
        TextColumn("{task.fields[shown]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    bar = Progress(*columns, console=_err, transient=False)
    task = bar.add_task(label, total=None, shown="")
    started = False

    def update(done: int, total: int) -> None:
        # Started on the first update, so a stage that fails while setting up prints only its error.
        nonlocal started
        if not started:
            bar.start()
            started = True
        bar.update(task, completed=done, total=total, shown=f"{done * scale:.0f}/{total * scale:.0f} {unit}")

    try:
        yield update
    finally:
        if started:
            bar.stop()


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def print_info(info: dict[str, Any]) -> None:
    """Prints `inspect_mcap`'s summary as tables."""
    _out.print(
        f"[bold]{info['file']}[/]  ({info['size_bytes'] / 1e6:.1f} MB, profile {info['profile']!r}, "
        f"written by {info['library']!r})"
    )
    if not info["complete"]:
        _out.print(f"[yellow]incomplete file: {info['reason']} (run `demotape recover`)[/]")
    demos = "-" if info["demos"] is None else str(info["demos"])
    _out.print(
        f"duration {info['duration_s']:.2f} s   recorded {_fmt(info['recorded_s'], '.2f')} s   "
        f"demos {demos}   messages {info['message_count']}   chunks {info['chunks']} "
        f"({', '.join(info['compression']) or 'unchunked'})"
    )
    table = Table(title="topics")
    for col in ("topic", "schema", "count", "rate (Hz)", "max gap (s)"):
        table.add_column(col, justify="left" if col in ("topic", "schema") else "right", no_wrap=True)
    for name, t in info["topics"].items():
        table.add_row(
            name, t["schema"] or "-", str(t["count"]), _fmt(t["rate_hz"], ".2f"), _fmt(t["max_gap_s"], ".3f")
        )
    _out.print(table)
    for name, values in info["metadata"].items():
        meta = Table(title=f"metadata {name}", show_header=False)
        meta.add_column("key", style="bold")
        meta.add_column("value", overflow="fold")
        for key, value in values.items():
            meta.add_row(key, _compact(value))
        _out.print(meta)
    for att in info["attachments"]:
        _out.print(f"attachment {att['name']} ({att['media_type']}, {att['size']} bytes)")


def _compact(value: str) -> str:
    """A JSON value on one line, shortened; anything else as it is."""
    try:
        parsed = json.loads(value)
    except ValueError:
        return value
    text = json.dumps(parsed, separators=(",", ":")) if isinstance(parsed, dict | list) else value
    return text if len(text) <= 300 else text[:297] + "..."
