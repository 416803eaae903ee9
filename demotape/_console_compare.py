"""`demotape compare`'s terminal output: the paired outcomes, the difference and the means side by side, each
shard's line, and the verdict last (rich, as _console.py's tables)."""

from __future__ import annotations

from typing import Any

from rich.table import Table

from demotape._console import _out
from demotape.lab.stats import rate


def print_compare(result: Any) -> None:
    """A `lab.compare.Comparison` as tables, its notes, then the verdict line."""
    o = result.overall
    _out.print(f"A: {result.a}\nB: {result.b}\ntask {result.task}: {', '.join(result.deployments)}")
    if o.pairs is not None:
        pairs = Table(
            title=f"paired outcomes ({o.a.trials} trials, {o.seeds} training seed{'' if o.seeds == 1 else 's'})"
        )
        for col in ("", "B succeeds", "B fails"):
            pairs.add_column(col, justify="left" if not col else "right")
        pairs.add_row("A succeeds", f"both {o.pairs.both}", f"only A {o.pairs.only_a}")
        pairs.add_row("A fails", f"only B {o.pairs.only_b}", f"neither {o.pairs.neither}")
        _out.print(pairs)
    sides = Table(title="side by side")
    for col in ("", "success", "mean final offset (cm)", "mean time to goal (s)"):
        sides.add_column(col, justify="left" if not col else "right")
    for name, side in (("A", o.a), ("B", o.b)):
        sides.add_row(
            name,
            rate(side.successes, side.trials, result.confidence),
            _num(side.final_offset_m, 100, ".1f"),
            _num(side.time_to_goal_s, 1, ".1f"),
        )
    _out.print(sides)
    if result.shards:
        _print_shards(result)
    mcnemar = "McNemar: not run (no pairs)" if o.mcnemar_p is None else f"McNemar exact p = {o.mcnemar_p:.3g}"
    level = f"{100 * result.confidence:g}%"
    _out.print(
        f"B - A: {100 * o.difference:+.1f} points ({level} bootstrap interval {100 * o.low:+.1f} to "
        f"{100 * o.high:+.1f}); {mcnemar}"
    )
    for note in result.notes:
        _out.print(f"note: {note}", style="yellow")
    _out.print(o.sentence, markup=False)


def _print_shards(result: Any) -> None:
    table = Table(title="per shard")
    for col in ("shard", "A", "B", "B - A", "interval", "McNemar p", "verdict"):
        table.add_column(col, justify="left" if col in ("shard", "verdict") else "right")
    for m in result.shards:
        table.add_row(
            m.label,
            f"{m.a.successes}/{m.a.trials}",
            f"{m.b.successes}/{m.b.trials}",
            f"{100 * m.difference:+.1f}",
            f"{100 * m.low:+.1f} to {100 * m.high:+.1f}",
            "-" if m.mcnemar_p is None else f"{m.mcnemar_p:.3g}",
            m.verdict,
        )
    _out.print(table)


def _num(value: float | None, scale: float, spec: str) -> str:
    return "-" if value is None else f"{value * scale:{spec}}"
