"""A study's success_vs_minutes.png: success against demo minutes per pose set and condition set, each point
the seeds' trials pooled with its 95% Wilson interval, the seeds' own range as a band."""

from __future__ import annotations

import os
from typing import Any

from .config import ExperimentConfig
from .stats import wilson


def _curve(ax: Any, points: list[tuple[float, dict[str, Any]]], style: str, label: str) -> None:
    """One success curve: the pooled rate with its 95% Wilson interval as error bars, and the range of the
    seeds' own rates as a band behind it."""
    xs = [m for m, _ in points]
    pooled = [100 * c["successes"] / c["trials"] for _, c in points]
    bounds = [wilson(c["successes"], c["trials"]) for _, c in points]
    low = [p - 100 * lo for p, (lo, _) in zip(pooled, bounds, strict=True)]
    high = [100 * hi - p for p, (_, hi) in zip(pooled, bounds, strict=True)]
    line = ax.errorbar(xs, pooled, yerr=[low, high], fmt=style, capsize=4, label=label)
    seeds_low = [100 * c["success_rate_min"] for _, c in points]
    seeds_high = [100 * c["success_rate_max"] for _, c in points]
    ax.fill_between(xs, seeds_low, seeds_high, color=line[0].get_color(), alpha=0.15, linewidth=0)


def _plot_conditions(ax: Any, rows: list[dict[str, Any]]) -> None:
    """A curve per condition set: success over all its conditions."""
    names = list(dict.fromkeys(name for r in rows for name in r.get("conditions", {})))
    for name, style in zip(names, ("d:", "v-.", "x:", "P-."), strict=False):
        cells = [(r["minutes"], r["conditions"][name]["overall"]) for r in rows if name in r.get("conditions", {})]
        _curve(ax, cells, style, f"all conditions of {name}")


def plot_success(config: ExperimentConfig, rows: list[dict[str, Any]], paper: dict[float, float]) -> None:
    """success_vs_minutes.png: a curve per pose set and condition set (`_curve`), the paper's points beside."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for key, style, label in (("default", "o-", "default poses"), ("holdout", "^--", "held-out poses")):
        have = [(r["minutes"], r[key]) for r in rows if key in r]
        if have:
            _curve(ax, have, style, label)
    _plot_conditions(ax, rows)
    points = [100 * v for v in paper.values()]
    # Hollow and larger, so the paper's points stay visible where a curve passes through them.
    ax.plot(list(paper), points, "s", markersize=12, markerfacecolor="none", markeredgewidth=1.5, label="paper")
    ax.set(
        xlabel="demonstration time (min)",
        ylabel="success (%): pooled, 95% interval, seed range",
        ylim=(-5, 105),
        title=f"success vs demo minutes ({config.preset}, {config.seeds} seed{'s' if config.seeds > 1 else ''})",
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = config.out_dir / ".success_vs_minutes.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, config.out_dir / "success_vs_minutes.png")
