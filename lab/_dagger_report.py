"""The DAgger part of a study's results: results.md's table (success against human minutes, BC and DAgger
side by side) and dagger_vs_bc.png."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .stats import rate


def _frac(cell: dict[str, Any] | None) -> str:
    return "-" if cell is None else rate(cell["successes"], cell["trials"])


def dagger_lines(bc_rows: list[dict[str, Any]], dagger: list[dict[str, Any]], weight: float) -> list[str]:
    """results.md's DAgger section: success against human minutes, BC and DAgger side by side."""
    lines = [
        "",
        "## DAgger: success against human minutes",
        "",
        "After each shard's first training, HG-DAgger rounds with the scripted teacher taking over "
        "(docs/teleop.md: the cup leaving the image centre, the tilt past the demos' range, or no progress "
        "for 3 s; it corrects to the goal and hands back), from start poses drawn like the demos' (cup "
        f"anywhere on its area; never the evaluation poses); corrections weighted {weight:g}x in training. "
        "Human minutes = demo minutes + every correction second.",
        "",
        "| start | seed | round | human minutes | corrections (s) | takeovers in collection | images | "
        "success, default poses | success, held-out poses |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for bc in bc_rows:
        for run in bc["seeds"]:
            mine = [d for d in dagger if d["shard"] == bc["name"] and d["seed"] == run["seed"]]
            if not mine:
                continue
            d0 = run["default"]
            h0 = run.get("holdout")
            lines.append(
                f"| {bc['name']} | {run['seed']} | 0 (BC) | {bc['minutes']:g} | 0 | - | {bc['images']} | "
                f"{_frac(d0)} | {_frac(h0)} |"
            )
            for d in mine:
                h = d.get("holdout")
                lines.append(
                    f"| {bc['name']} | {d['seed']} | {d['round']} | {d['human_minutes']:.2f} | "
                    f"{d['correction_s']:.0f} | {d['collect']['takeovers']} | {d['images']} | "
                    f"{_frac(d['default'])} | {_frac(h)} |"
                )
    return lines


def plot_dagger(out: Path, bc_rows: list[dict[str, Any]], dagger: list[dict[str, Any]]) -> None:
    """dagger_vs_bc.png: success against human minutes, the BC curve and each shard's DAgger rounds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.plot(
        [r["minutes"] for r in bc_rows],
        [100 * r["default"]["success_rate_mean"] for r in bc_rows],
        "o-",
        color="0.4",
        label="behaviour cloning (mean over seeds)",
    )
    for name in dict.fromkeys(d["shard"] for d in dagger):
        bc = next(r for r in bc_rows if r["name"] == name)
        xs, ys = [bc["minutes"]], [100 * bc["default"]["success_rate_mean"]]
        for r in range(1, max(d["round"] for d in dagger) + 1):
            mine = [d for d in dagger if d["shard"] == name and d["round"] == r]
            if mine:
                xs.append(sum(d["human_minutes"] for d in mine) / len(mine))
                ys.append(100 * sum(d["default"]["success_rate"] for d in mine) / len(mine))
        ax.plot(xs, ys, "s--", label=f"DAgger from {name}")
    ax.set(xlabel="human minutes (demos + corrections)", ylabel="success, default poses [%]", ylim=(0, 105))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    tmp = out / ".dagger_vs_bc.png.tmp"
    fig.savefig(tmp, format="png")
    plt.close(fig)
    tmp.replace(out / "dagger_vs_bc.png")
