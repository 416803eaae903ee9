"""`demotape check`: a quality report on sessions and shards before training, and the edits that would
remove what it found (`--fix-suggest`); `demotape demos`: a session's demos with their quality flags.

The rules are in `_check_rules.py`, their thresholds in `recorder.config.CheckConfig` (shared with teleop's
live camera warnings); the sensors' (named cameras, the wrench) in `_check_sensors.py`; a staged task's stages
(its sessions' stage events) in `_check_stages.py`. A session's edits are applied first: what a drop or trim
already removed is not reported again.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from demotape.recorder.config import CheckConfig
from demotape.recorder.edits import removed_intervals

from ._check_read import CheckInput, Finding, read_session, read_shard
from ._check_rules import RULES, demo_measures
from ._check_sensors import SENSOR_RULES
from ._check_stage_read import StageTrack
from ._check_stages import STAGE_RULES, stage_summary
from .errors import DatasetError


class InputReport(NamedTuple):
    """What `check` found in one input (a session file, or one source session of a shard).

    Attributes:
        path: the file or shard directory.
        kind: "session" or "shard".
        session_id: its session id.
        demos: one row per demo as recorded (see `demo_rows`).
        findings: what was found, in the order of the rules.
        stages: a staged task's session's stage summary (`stage_summary`); None for a task without stages and
            for shards.
    """

    path: Path
    kind: str
    session_id: str
    demos: list[dict[str, Any]]
    findings: list[Finding]
    stages: dict[str, Any] | None = None

    @property
    def label(self) -> str:
        """The input as the report names it: a session's file name, a shard's name and source session."""
        return self.path.name if self.kind == "session" else f"{self.path.name}:{self.session_id[:8]}"


class CheckReport(NamedTuple):
    """The whole report: one entry per input, and the thresholds used."""

    inputs: list[InputReport]
    config: CheckConfig

    @property
    def clean(self) -> bool:
        """Nothing was found."""
        return not any(r.findings for r in self.inputs)

    def to_dict(self) -> dict[str, Any]:
        """The `--json` object."""
        return {
            "clean": self.clean,
            "findings": sum(len(r.findings) for r in self.inputs),
            "thresholds": self.config.to_dict(),
            "inputs": [_input_dict(r) for r in self.inputs],
            "fix_suggest": fix_commands(self),
        }


def _input_dict(r: InputReport) -> dict[str, Any]:
    out: dict[str, Any] = {
        "path": str(r.path),
        "kind": r.kind,
        "session_id": r.session_id,
        "demos": r.demos,
        "findings": [f._asdict() for f in r.findings],
    }
    if r.stages is not None:  # a staged task's session only: every other input's object is as it was
        out["stages"] = r.stages
    return out


def read_inputs(path: Path, config: CheckConfig) -> list[CheckInput]:
    """A session file or a shard directory as `check` inputs.

    Raises:
        DatasetError: it does not exist or cannot be read as either.
    """
    if path.is_dir():
        return read_shard(path, config)
    if not path.exists():
        raise DatasetError(f"no such session or shard: {path}")
    return [read_session(path, config)]


def demo_rows(c: CheckInput, findings: Sequence[Finding]) -> list[dict[str, Any]]:
    """Per demo as recorded: index, start [s after the input's first stamp], recorded and kept seconds, frames,
    mean flange speed [m/s], path [m], RMS jerk [m/s^3], status (kept, dropped, trimmed) and the checks that
    flag it."""
    kept = {d.demo: d for d in c.demos}
    rows = []
    for k, (start, end) in enumerate(c.recorded):
        d = kept.get(k)
        row: dict[str, Any] = {
            "demo": k,
            "start_s": c.seconds(start),
            "duration_s": (end - start) / 1e9,
            "status": "dropped" if d is None else "kept",
            "flags": sorted({f.check for f in findings if f.demo == k}),
        }
        if k in c.edits.trims and d is not None:
            lo, hi = c.edits.trims[k]
            row["status"] = f"trimmed {lo:g}-{hi:g} s"
        if d is not None:
            m = demo_measures(c, d)
            row.update(
                kept_s=m["duration_s"], frames=m["frames"], speed_mps=m["speed_mps"], path_m=m["path_m"], jerk=m["jerk"]
            )
        else:
            row.update(kept_s=0.0, frames=0, speed_mps=None, path_m=None, jerk=None)
        if c.stages is not None:
            row["stages"] = _demo_stages(c.stages, k)
        rows.append(row)
    return rows


def _demo_stages(track: StageTrack, k: int) -> dict[str, Any]:
    """A staged session's demo row's `stages`: finished, the stages done with their time [s], where it
    stopped (None: finished) and whether it ran out of time there."""
    d = track.demos[k]
    return {
        "finished": d.finished,
        "done": [{"stage": name, "seconds": s} for name, s in d.done],
        "stopped_at": d.stopped_at,
        "out_of_time": d.out_of_time,
        "events": d.events,
    }


def check(paths: Sequence[str | Path], config: CheckConfig | None = None) -> CheckReport:
    """Checks sessions and shards (docs/cli.md, `demotape check`).

    Args:
        paths: session files and shard directories.
        config: the thresholds.

    Raises:
        DatasetError: an input that cannot be read (no such file, not MCAP, no images, not a shard, a sidecar
            of another session or a corrupt one).
    """
    config = config or CheckConfig()
    out = []
    for path in paths:
        for c in read_inputs(Path(path), config):
            findings = list(c.findings)
            if len(c.frames):
                for rule in (*RULES, *SENSOR_RULES, *STAGE_RULES):
                    findings += _not_removed(c, rule(c, config))
            stages = stage_summary(c.stages) if c.stages is not None else None
            out.append(InputReport(c.path, c.kind, c.session_id, demo_rows(c, findings), findings, stages))
    return CheckReport(out, config)


def _not_removed(c: CheckInput, findings: list[Finding]) -> list[Finding]:
    """The findings that do not lie wholly in what the edits took out (a dropped demo, a trimmed-off end)."""
    if not c.edits or not c.recorded:
        return findings
    starts, ends = (np.array(x, dtype=np.int64) for x in zip(*c.recorded, strict=True))
    a, b = removed_intervals(starts, ends, c.edits)
    slack = 1e9 / 30  # a stretch's last frame may stand one frame period past the cut

    def removed(f: Finding) -> bool:
        if f.start_s is None or f.end_s is None:
            return False
        lo, hi = c.t0 + f.start_s * 1e9, c.t0 + f.end_s * 1e9
        return bool(np.any((a <= lo + slack) & (hi <= b + slack)))

    return [f for f in findings if not removed(f)]


def _window(row: dict[str, Any], findings: list[Finding], config: CheckConfig) -> tuple[float, float] | None:
    """The kept window [s after the demo's start] that leaves out the stretch findings at a demo's ends, or
    None where the demo should be dropped (a whole-demo finding, a stretch inside it, too little left)."""
    if any(f.whole_demo for f in findings):
        return None
    lo, hi = 0.0, row["duration_s"]
    status = row["status"]
    if status.startswith("trimmed"):
        lo, hi = (float(x) for x in status.split()[1].split("-"))
    margin = 0.05
    for f in sorted(findings, key=lambda f: f.start_s or 0.0):
        if f.start_s is None or f.end_s is None:
            return None
        a, b = f.start_s - row["start_s"], f.end_s - row["start_s"]
        if a <= lo + margin:
            lo = max(lo, b)
        elif b >= hi - margin:
            hi = min(hi, a)
        else:
            return None
    if hi - lo < config.min_kept_s:
        return None
    return math.ceil(lo * 1000) / 1000, math.floor(hi * 1000) / 1000


def fix_commands(report: CheckReport) -> list[str]:
    """The `demotape demos drop/trim` (and `recover`) commands that would remove what the report found inside
    demos; findings outside demos (a camera gap while repositioning) need none."""
    out = []
    for r in report.inputs:
        if r.kind != "session":
            continue
        path = shlex.quote(str(r.path))
        if any(f.check == "incomplete" for f in r.findings):
            out.append(f"demotape recover {path}")
            continue
        drops = []
        for row in r.demos:
            mine = [f for f in r.findings if f.demo == row["demo"]]
            if not mine or row["status"] == "dropped":
                continue
            window = _window(row, mine, report.config)
            if window is None:
                drops.append(str(row["demo"]))
                continue
            if row["status"].startswith("trimmed"):
                out.append(f"demotape demos keep {path} {row['demo']}")
            out.append(f"demotape demos trim {path} {row['demo']} --start {window[0]:g} --end {window[1]:g}")
        if drops:
            out.insert(len(out), f"demotape demos drop {path} {' '.join(drops)}")
    return out


def stage_lines(label: str, summary: dict[str, Any]) -> list[str]:
    """`check`'s text for one input's stage summary: a headline, then one line per stage.

    Args:
        label: the input, as the findings table names it.
        summary: `stage_summary`'s.
    """
    s = summary
    head = f"stages of {label} ({', '.join(s['stages'])}):"
    if not s["judged"]:
        return [f"{head} no stage events in its {s['demos']} demos: not judged"]
    share = f"{s['share']:.0%}"
    lines = [
        f"{head} {s['finished']} of {s['judged']} demos reached every stage ({share}); "
        f"{s['dropped']} dropped; kept: {s['kept_finished']} of {s['kept']}"
    ]
    width = max(len(name) for name in s["stages"])
    for row in s["per_stage"]:
        line = f"  {row['stage']:<{width}}  reached by {row['reached']} of {s['judged']}"
        if row["median_s"] is not None:
            line += f", median {row['median_s']:.2f} s"
        if row["stopped"]:
            timed = f" ({row['out_of_time']} out of time)" if row["out_of_time"] else ""
            line += f"; {row['stopped']} stopped here{timed}"
        lines.append(line)
    return lines
