"""A deployment's report.json: success and time to goal per pose and overall, and every trial's outcome; under
conditions (`deploy --conditions`) also success per condition, and a report.md table of it; for a task with
`[[stage]]`s also success and median time per stage and where failed trials stopped (lab/_stage_report.py),
and report.md's tables of them."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from demotape._io import write_text_atomic
from demotape.robot import StartPose
from demotape.robot import Task as TaskSpec

from ._sim_trial import TrialResult
from ._stage_report import stage_markdown, stage_report
from .conditions import Condition
from .config import DeployConfig
from .stats import interval_field, rate


def finish(
    config: DeployConfig,
    task: TaskSpec,
    poses: list[StartPose],
    results: list[TrialResult],
    conditions: list[Condition] | None = None,
) -> dict[str, Any]:
    """The report of `results` (in any order) in condition, pose and trial order, written to out_dir/report.json
    (and, under conditions or for a staged task, out_dir/report.md)."""
    names = [None] if conditions is None else [c.name for c in conditions]
    order = {
        (c, p.name, t): (j * len(poses) + k) * config.trials + t
        for j, c in enumerate(names)
        for k, p in enumerate(poses)
        for t in range(config.trials)
    }
    ordered = sorted(results, key=lambda r: order[(r.condition, r.pose, r.trial)])
    report = _report(config, task, poses, ordered)
    if task.stages:
        report.update(stage_report(task, poses, ordered))
    markdown = []
    if conditions is not None:
        report["conditions"] = [
            {
                "condition": c.name,
                "description": c.description,
                **_summary([r for r in ordered if r.condition == c.name]),
                "scene": c.scene.to_dict(),
            }
            for c in conditions
        ]
        markdown.append(_markdown(config, report))
    if task.stages:
        markdown.append(stage_markdown(config, task, report))
    if markdown:
        write_text_atomic(config.out_dir / "report.md", "\n".join(markdown))
    write_text_atomic(config.out_dir / "report.json", json.dumps(report, indent=2) + "\n")
    return report


def _summary(rs: list[TrialResult]) -> dict[str, Any]:
    times = [r.time_to_goal_s for r in rs if r.time_to_goal_s is not None]
    successes = sum(r.success for r in rs)
    return {
        "trials": len(rs),
        "successes": successes,
        "success_rate": successes / len(rs) if rs else None,
        "interval_95": interval_field(successes, len(rs)),
        "mean_time_to_goal_s": float(np.mean(times)) if times else None,
    }


def _trial(r: TrialResult) -> dict[str, Any]:
    d = {**r._asdict(), "path": str(r.path)}
    # Left out where None: reports read as before them (a task without stages has no stages, nor stopped_at).
    for key in ("condition", "final_yaw_deg", "stalled_s", "stages", "stopped_at", "stopped_by"):
        if d[key] is None:
            del d[key]
    if r.stages is not None:
        d["stages"] = [s._asdict() for s in r.stages]
    return d


def _report(config: DeployConfig, task: TaskSpec, poses: list[StartPose], results: list[TrialResult]) -> dict[str, Any]:
    return {
        "format_version": 1,
        "kind": "demotape.deploy",
        "config": config.to_dict(),
        "task": {"name": task.name, "digest": task.digest()},
        "overall": {
            **_summary(results),
            "loop_hz_median": float(np.median([r.loop_hz for r in results])),
            "takeovers": sum(r.takeovers for r in results),
            "takeover_s": sum(r.takeover_s for r in results),
            "trials_with_takeover": sum(r.takeovers > 0 for r in results),
            "stalled": sum(r.stalled_s is not None for r in results),
        },
        "poses": [{"pose": p.name, **_summary([r for r in results if r.pose == p.name])} for p in poses],
        "trials": [_trial(r) for r in results],
    }


def _markdown(config: DeployConfig, report: dict[str, Any]) -> str:
    """Success per condition beside the overall, with each condition's mean final offset."""
    trials = report["trials"]
    lines = [
        f"# Deployment under conditions `{config.conditions}`",
        "",
        f"Policy `{config.policy}`, {len(report['poses'])} poses x {config.trials} trials per condition.",
        "",
        "| condition | what | successes (95% interval) | mean final offset | mean time to goal |",
        "|---|---|---|---|---|",
    ]
    rows = [*report["conditions"], {"condition": "all", "description": "every condition", **report["overall"]}]
    for row in rows:
        kept = [t for t in trials if row["condition"] in ("all", t.get("condition"))]
        offset = float(np.mean([t["final_offset_m"] for t in kept])) * 100 if kept else float("nan")
        ttg = row["mean_time_to_goal_s"]
        lines.append(
            f"| {row['condition']} | {row['description']} | {rate(row['successes'], row['trials'])} | "
            f"{offset:.1f} cm | "
            f"{'-' if ttg is None else f'{ttg:.1f} s'} |"
        )
    return "\n".join(lines) + "\n"
