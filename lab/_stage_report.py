"""A staged task's numbers in a deployment's report (report.json, report.md) and a study's results (results.json,
results.md): success per stage, median time per stage, where failed trials stopped. A task without `[[stage]]`
has none of them: its reports read as before stages existed."""

from __future__ import annotations

import statistics
from typing import Any

from demotape.robot import StartPose
from demotape.robot import Task as TaskSpec

from ._sim_trial import TrialResult
from ._study_conditions import over_seeds
from .config import DeployConfig
from .stats import interval_field, interval_text, percent

WHY = (("time_limit", "a stage's time limit"), ("stall", "the stall rule"), ("timeout", "the trial's timeout"))


def _stage_cells(task: TaskSpec, results: list[TrialResult]) -> list[dict[str, Any]]:
    """Per stage, in order: the trials that reached its goal, and the median time of those that did."""
    out = []
    for k, stage in enumerate(task.stages):
        times = [t for r in results if r.stages is not None and (t := r.stages[k].time_s) is not None]
        reached = len(times)
        out.append(
            {
                "stage": stage.name,
                "kind": stage.kind,
                "trials": len(results),
                "successes": reached,
                "success_rate": reached / len(results) if results else None,
                "interval_95": interval_field(reached, len(results)),
                "median_time_s": statistics.median(times) if times else None,
            }
        )
    return out


def _stopped(task: TaskSpec, results: list[TrialResult]) -> dict[str, int]:
    """How many of `results` stopped at each stage (every stage named, 0 where none did)."""
    return {s.name: sum(r.stopped_at == s.name for r in results) for s in task.stages}


def stage_report(task: TaskSpec, poses: list[StartPose], results: list[TrialResult]) -> dict[str, Any]:
    """report.json's entries of a staged task: `stages` (success and median time per stage) and `stopped_at`
    (where the failed trials stopped, in all and per start pose, and why)."""
    return {
        "stages": _stage_cells(task, results),
        "stopped_at": {
            "overall": _stopped(task, results),
            "poses": {p.name: _stopped(task, [r for r in results if r.pose == p.name]) for p in poses},
            "why": {key: sum(r.stopped_by == key for r in results) for key, _ in WHY},
        },
    }


def _rate(successes: int, trials: int) -> str:
    return f"{percent(successes, trials)} ({interval_text(successes, trials)})" if trials else "-"


def stage_markdown(config: DeployConfig, task: TaskSpec, report: dict[str, Any]) -> str:
    """report.md's tables of a staged task: success and median time per stage, and where failed trials stopped
    per start pose."""
    overall, names = report["overall"], [s.name for s in task.stages]
    lines = [
        f"# Deployment of task `{task.name}`, stage by stage",
        "",
        f"Policy `{config.policy}`, {len(report['poses'])} poses x {config.trials} trials"
        f"{' per condition' if config.conditions is not None else ''}. A trial succeeds when every stage's goal "
        "has held, in order; a stage's time runs from its start (the end of the stage before) to its end, its "
        "median over the trials that reached it.",
        "",
        "| stage | kind | reached | success (95% interval) | median time |",
        "|---|---|---|---|---|",
    ]
    for s in report["stages"]:
        median = "-" if s["median_time_s"] is None else f"{s['median_time_s']:.1f} s"
        lines.append(
            f"| {s['stage']} | {s['kind']} | {s['successes']}/{s['trials']} | "
            f"{_rate(s['successes'], s['trials'])} | {median} |"
        )
    lines.append(
        f"| every stage | | {overall['successes']}/{overall['trials']} | "
        f"{_rate(overall['successes'], overall['trials'])} | |"
    )
    stopped = report["stopped_at"]
    lines += [
        "",
        "## Where failed trials stopped",
        "",
        f"| start pose | failed | {' | '.join(names)} |",
        "|---|---|" + "---|" * len(names),
    ]
    for pose, counts in [*stopped["poses"].items(), ("all", stopped["overall"])]:
        lines.append(f"| {pose} | {sum(counts.values())} | {' | '.join(str(counts[n]) for n in names)} |")
    why = ", ".join(f"{text} {stopped['why'][key]}" for key, text in WHY)
    return "\n".join([*lines, "", f"Stopped by: {why}.", ""])


def stage_outcome(report: dict[str, Any]) -> dict[str, Any] | None:
    """One deployment's success per stage, by stage name (None: its task has no stages)."""
    if "stages" not in report:
        return None
    keys = ("trials", "successes", "success_rate")
    return {s["stage"]: {k: s[k] for k in keys} for s in report["stages"]}


def stages_over_seeds(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """A shard's success per stage per pose set ("default", "holdout"), over its seeds (`over_seeds`)."""
    out: dict[str, Any] = {}
    for key in ("default", "holdout"):
        got = [r["stages"][key] for r in runs if key in r.get("stages", {})]
        if got:
            names = list(dict.fromkeys(n for g in got for n in g))
            out[key] = {n: over_seeds([g[n] for g in got if n in g]) for n in names}
    return out
