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

from demotape.robot import TWIST_AXES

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


@contextmanager
def stage_progress(enabled: bool = True) -> Iterator[Callable[[str, int, int], None]]:
    """A stderr progress bar over named stages; yields update(stage, done, total)."""
    if not enabled:
        yield lambda stage, done, total: None
        return
    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TaskProgressColumn(),
        TimeElapsedColumn(),
        console=_err,
        transient=True,
    )
    tasks: dict[str, Any] = {}
    with bar:

        def update(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done, total=total)

        yield update


def print_table_one(shards: list[Any]) -> None:
    """The paper's Table I analog for the shards `slice` wrote."""
    table = Table(title="training sets")
    for col in (
        "training set",
        "demo time (min)",
        "images",
        "train / val",
        "demos",
        "recorded (s)",
        "dropped",
    ):
        table.add_column(col, justify="left" if col == "training set" else "right", no_wrap=True)
    for s in shards:
        dropped = ", ".join(f"{k} {v}" for k, v in s.dropped.items()) or "0"
        table.add_row(
            s.name,
            f"{s.demo_minutes:g}",
            str(s.images),
            f"{s.train_images} / {s.val_images}",
            str(s.demos),
            f"{s.recorded_s:.1f}",
            dropped,
        )
    _out.print(table)
    for s in shards:
        _out.print(str(s.path), highlight=False)


def print_shard(summary: dict[str, Any]) -> None:
    """`demotape dataset info` as text."""
    s = summary
    _out.print(
        f"[bold]{s['name']}[/]  {s['path']}  (format {s['format_version']}, {s['files']} file(s), "
        f"{s['bytes'] / 1e6:.1f} MB)"
    )
    img = s["image"] or {}
    _out.print(
        f"demo time {s['demo_minutes']:g} min   images {s['frames']} (train {s['frames_train']}, "
        f"val {s['frames_val']})   demos {s['demos_train']} train / {s['demos_val']} val   "
        f"recorded {s['recorded_seconds']:.1f} s   image {img.get('width')}x{img.get('height')} jpeg"
    )
    task = s.get("task") or {}
    _out.print(f"task {task.get('name')} (digest {task.get('digest')}, from {task.get('source')})", highlight=False)
    dropped = ", ".join(f"{k} {v}" for k, v in s["dropped"].items()) or "none"
    _out.print(f"dropped: {dropped}")
    _out.print("twist mean " + "  ".join(f"{n} {v:+.4f}" for n, v in zip(TWIST_AXES, s["twist_mean"], strict=True)))
    _out.print("twist std  " + "  ".join(f"{n} {v:.4f}" for n, v in zip(TWIST_AXES, s["twist_std"], strict=True)))
    if s.get("sensors"):
        _print_shard_sensors(s["sensors"])
    for src in s["sources"]:
        _out.print(
            f"source {src['path']} ({src['kind']}, session {src['session_id'][:8]}, {src['frames_used']} frames)",
            highlight=False,
        )


def _print_shard_sensors(sensors: dict[str, Any]) -> None:
    """A shard's sensors beyond the wrist camera (the manifest's `sensors`), a line each."""
    for c in sensors.get("cameras", []):
        where = f"{c.get('mount')} mount, {c.get('fovy_deg')} deg"
        _out.print(
            f"camera {c['name']}: {c['column']} {c.get('width')}x{c.get('height')} at {c.get('rate_hz')} Hz ({where})"
        )
    w = sensors.get("wrench")
    if w:
        _out.print(f"wrench: {', '.join(w['columns'])} [{w['units']}] in {w['frame']}, {w['rule']}", highlight=False)
        _out.print(
            "wrench mean "
            + "  ".join(f"{v:+.3f}" for v in w["mean"])
            + "   std "
            + "  ".join(f"{v:.3f}" for v in w["std"])
        )
    if sensors.get("gripper"):
        _out.print(f"gripper: {', '.join(sensors['gripper']['columns'])}", highlight=False)


def print_replay(report: dict[str, Any]) -> None:
    """The replay's short table: per-axis MAE/RMSE overall, cosine similarities, the worst windows."""
    table = Table(title=f"policy vs teacher over {report['frames']} recorded frames")
    table.add_column("", style="bold")
    for a in TWIST_AXES:
        table.add_column(a, justify="right")
    table.add_row("MAE", *(f"{report['mae'][a]:.4f}" for a in TWIST_AXES))
    table.add_row("RMSE", *(f"{report['rmse'][a]:.4f}" for a in TWIST_AXES))
    _out.print(table)
    _out.print(
        f"cosine similarity: linear {_fmt(report['cosine_linear'], '.3f')}, "
        f"angular {_fmt(report['cosine_angular'], '.3f')}"
    )
    for n, w in enumerate(report["worst_windows"][:5], start=1):
        _out.print(
            f"worst #{n}: error {w['mean_error']:.2f} in demo {w['demo']} of {w['session_id'][:8]} "
            f"at {w['start_s']:.1f}-{w['end_s']:.1f} s"
        )


def print_deploy(report: dict[str, Any]) -> None:
    """Success rate and time to goal per start pose and overall."""
    table = Table(title="closed-loop deployment")
    for col in ("pose", "trials", "successes", "success rate", "95% interval", "mean time to goal (s)"):
        table.add_column(col, justify="left" if col == "pose" else "right")
    for row in [*report["poses"], {"pose": "overall", **report["overall"]}]:
        table.add_row(
            row["pose"],
            str(row["trials"]),
            str(row["successes"]),
            *_rate_cells(row["successes"], row["trials"]),
            _fmt(row["mean_time_to_goal_s"], ".1f"),
        )
    _out.print(table)
    if "stages" in report:  # a staged task: how far the trials got (report.md has it per start pose)
        _print_stages(report)
    if "conditions" in report:  # deploy --conditions: every pose under each condition
        by = Table(title="per condition (report.md)")
        for col in ("condition", "trials", "successes", "success rate", "95% interval", "mean time to goal (s)"):
            by.add_column(col, justify="left" if col == "condition" else "right")
        for row in report["conditions"]:
            by.add_row(
                row["condition"],
                str(row["trials"]),
                str(row["successes"]),
                *_rate_cells(row["successes"], row["trials"]),
                _fmt(row["mean_time_to_goal_s"], ".1f"),
            )
        _out.print(by)
    _out.print(f"closed loop ran at {report['overall']['loop_hz_median']:.0f} Hz (median over trials)")
    overall = report["overall"]
    if report["config"].get("takeover"):
        _out.print(
            f"takeovers ({report['config']['takeover']}): {overall['takeovers']} in "
            f"{overall['trials_with_takeover']} of {overall['trials']} trials, {overall['takeover_s']:.1f} s of "
            "corrections (record button on: `demotape slice` picks them up)"
        )


def _rate_cells(successes: int, trials: int) -> tuple[str, str]:
    """A success rate and its 95% Wilson interval as two table cells (lab/stats.py: 215/216 is 99.5%)."""
    from demotape.lab.stats import interval_text, percent

    return percent(successes, trials), interval_text(successes, trials)


def _print_stages(report: dict[str, Any]) -> None:
    """A staged task's deployment: per stage, the trials that reached its goal, its median time, and how many
    failed trials stopped there; then why they stopped."""
    stopped = report["stopped_at"]["overall"]
    table = Table(title="per stage (report.md: per start pose)")
    for col in ("stage", "kind", "reached", "success rate", "95% interval", "median time (s)", "stopped here"):
        table.add_column(col, justify="left" if col in ("stage", "kind") else "right")
    for row in report["stages"]:
        table.add_row(
            row["stage"],
            row["kind"],
            f"{row['successes']} of {row['trials']}",
            *_rate_cells(row["successes"], row["trials"]),
            _fmt(row["median_time_s"], ".1f"),
            str(stopped.get(row["stage"], 0)),
        )
    _out.print(table)
    said = [f"{n} by {key.replace('_', ' ')}" for key, n in report["stopped_at"]["why"].items() if n]
    if said:
        _out.print(f"failed trials stopped: {', '.join(said)}")


def warn_line(line: str) -> None:
    """One warning line on stderr (above a progress bar, when one runs)."""
    _err.print(f"[yellow]warning: {line}[/]")


def say_line(line: str) -> None:
    """One line on stderr as it is (above a progress bar, when one runs): a learner's news while recording."""
    _err.print(line, markup=False, highlight=False, soft_wrap=True)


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
    edits = info.get("edits")
    if edits:
        trimmed = ", ".join(f"{d} to {lo:g}-{hi:g} s" for d, (lo, hi) in edits["trimmed"].items()) or "none"
        _out.print(
            f"edits ({edits['sidecar']}): dropped {', '.join(map(str, edits['dropped'])) or 'none'}; "
            f"trimmed {trimmed}; as recorded: {info['demos_as_recorded']} demos, "
            f"{info['recorded_s_as_recorded']:.2f} s"
        )
    table = Table(title="topics")
    for col in ("topic", "schema", "count", "rate (Hz)", "max gap (s)"):
        table.add_column(col, justify="left" if col in ("topic", "schema") else "right", no_wrap=True)
    for name, t in info["topics"].items():
        table.add_row(name, t["schema"] or "-", str(t["count"]), _fmt(t["rate_hz"], ".2f"), _fmt(t["max_gap_s"], ".3f"))
    _out.print(table)
    if info.get("sensors"):
        _print_session_sensors(info["sensors"])
    for name, values in info["metadata"].items():
        meta = Table(title=f"metadata {name}", show_header=False)
        meta.add_column("key", style="bold")
        meta.add_column("value", overflow="fold")
        for key, value in values.items():
            meta.add_row(key, _compact(value))
        _out.print(meta)
    for att in info["attachments"]:
        _out.print(f"attachment {att['name']} ({att['media_type']}, {att['size']} bytes)")


def _print_session_sensors(sensors: dict[str, Any]) -> None:
    """`info`'s sensors table: each camera, the wrench and the gripper with their counts and rates."""
    table = Table(title="sensors")
    for col in ("sensor", "topic", "count", "rate (Hz)", "declared (Hz)", "max gap (s)"):
        table.add_column(col, justify="left" if col in ("sensor", "topic") else "right", no_wrap=True)
    for name, c in sensors["cameras"].items():
        table.add_row(f"camera {name}", c["topic"], str(c["frames"]), _fmt(c["rate_hz"], ".2f"),
                      _fmt(c["declared_hz"], "g"), _fmt(c["max_gap_s"], ".3f"))  # fmt: skip
    if "wrench" in sensors:
        w = sensors["wrench"]
        table.add_row("wrench", w["topic"], str(w["samples"]), _fmt(w["rate_hz"], ".2f"), _fmt(w["declared_hz"], "g"),
                      _fmt(w["max_gap_s"], ".3f"))  # fmt: skip
    for part, g in sensors.get("gripper", {}).items():
        table.add_row(f"gripper {part}", g["topic"], str(g["count"]), _fmt(g["rate_hz"], ".2f"), "-", "-")
    _out.print(table)


def print_lerobot(summary: dict[str, Any]) -> None:
    """`demotape info DIR` of a LeRobot dataset as text."""
    s = summary
    _out.print(
        f"[bold]{s['path']}[/]  (LeRobot {s['codebase_version']}, {s['files']['data']} data file(s), "
        f"{s['files']['videos']} video file(s), {s['files']['bytes'] / 1e6:.1f} MB)",
        highlight=False,
    )
    splits = ", ".join(f"{k} {v}" for k, v in s["splits"].items()) or "none"
    _out.print(
        f"episodes {s['episodes']}   frames {s['frames']} at {s['fps']} fps ({s['seconds']:.1f} s)   splits {splits}"
    )
    _out.print(f"tasks: {'; '.join(s['tasks']) or 'none'}")
    table = Table(title="features")
    for col in ("feature", "dtype", "shape", "names"):
        table.add_column(col, no_wrap=col != "names", overflow="fold")
    for name, f in s["features"].items():
        table.add_row(name, f["dtype"], str(list(f["shape"])), ", ".join(f["names"] or []) or "-")
    _out.print(table)
    _out.print(f"action: {s['action']}", highlight=False)
    if s["demotape"]:
        r = s["demotape"].get("resampling") or {}
        _out.print(
            f"exported by demotape from shard {(s['demotape'].get('shard') or {}).get('name')}: "
            f"{r.get('frames')} of {r.get('shard_frames')} frames at {r.get('fps')} fps, "
            f"largest capture-time offset {r.get('max_offset_ms')} ms",
            highlight=False,
        )


def _compact(value: str) -> str:
    """A JSON value on one line, shortened; anything else as it is."""
    try:
        parsed = json.loads(value)
    except ValueError:
        return value
    text = json.dumps(parsed, separators=(",", ":")) if isinstance(parsed, dict | list) else value
    return text if len(text) <= 300 else text[:297] + "..."


def _num(value: Any, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def print_demos(report: Any) -> None:
    """Prints `dataset.check`'s demo rows, one table per session."""
    for r in report.inputs:
        table = Table(title=f"{r.path} ({len(r.demos)} demos)")
        for col in ("demo", "start (s)", "duration (s)", "kept (s)", "frames", "speed (m/s)", "status", "flags"):
            table.add_column(col, justify="left" if col in ("status", "flags") else "right", no_wrap=col != "flags")
        for row in r.demos:
            table.add_row(
                str(row["demo"]),
                f"{row['start_s']:.2f}",
                f"{row['duration_s']:.2f}",
                f"{row['kept_s']:.2f}",
                str(row["frames"]),
                _num(row["speed_mps"], ".3f"),
                row["status"],
                ", ".join(row["flags"]) or "-",
            )
        _out.print(table)


def print_check(report: Any) -> None:
    """Prints `dataset.check`'s findings as one table, a staged task's sessions' stage summaries, then a
    one-line verdict."""
    from demotape.dataset.check import stage_lines

    n = sum(len(r.findings) for r in report.inputs)
    if n:
        table = Table(title="check")
        for col in ("input", "check", "demo", "from (s)", "to (s)", "what"):
            table.add_column(col, justify="right" if col in ("demo", "from (s)", "to (s)") else "left")
        for r in report.inputs:
            for f in r.findings:
                table.add_row(
                    r.label,
                    f.check,
                    "-" if f.demo is None else str(f.demo),
                    _num(f.start_s, ".2f"),
                    _num(f.end_s, ".2f"),
                    f.detail,
                )
        _out.print(table)
    for r in report.inputs:
        for line in stage_lines(r.label, r.stages) if r.stages is not None else ():
            _out.print(line, highlight=False, markup=False, soft_wrap=True)
    inputs = len(report.inputs)
    verdict = f"{n} findings in {sum(1 for r in report.inputs if r.findings)} of {inputs} inputs" if n else "clean"
    _err.print(f"check: {verdict} ({inputs} input{'' if inputs == 1 else 's'})")
