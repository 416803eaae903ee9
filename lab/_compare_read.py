"""What `demotape compare` reads of a deploy run or a study: every trial's outcome under its key where they were
kept, else the success counts per training seed, shard, pose set and condition.

A trial's key says which start and noise it had: a study deploys every training seed's policy from the same
poses, trial for trial, with the seed's noise (lab/study.py), so two studies of a task with the same seeds ran the
same trials. Where a study kept only counts (results.json before format 2, without its deploy/ folder), the
counts are read and the comparison cannot pair trials.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from .config import condition_set_name
from .errors import LabError

DEPLOY_FILE = "report.json"
STUDY_FILE = "results.json"


class CellKey(NamedTuple):
    """Which deployment a trial belongs to: training seed (a deploy run's seed), shard (None for a deploy run),
    pose set, condition set and condition (None without conditions)."""

    seed: int
    shard: str | None
    poses: str
    conditions: str | None
    condition: str | None

    def text(self) -> str:
        """ "seed 2, shelf-16, holdout poses": as a refusal names it."""
        parts = [f"seed {self.seed}", *([self.shard] if self.shard else []), f"{self.poses} poses"]
        if self.condition is not None:
            parts.append(f"condition {self.conditions}/{self.condition}" if self.conditions else self.condition)
        return ", ".join(parts)


class TrialKey(NamedTuple):
    """One trial: its deployment, start pose and index (its start noise)."""

    cell: CellKey
    pose: str
    trial: int

    def text(self) -> str:
        return f"{self.cell.text()}, pose {self.pose}, trial {self.trial}"


class Outcome(NamedTuple):
    """A trial's outcome: success, final offset from the goal in [m] and time to goal in [s] (None: not reached
    or not recorded)."""

    success: bool
    final_offset_m: float | None
    time_to_goal_s: float | None


class Cell(NamedTuple):
    """A deployment's counts: successes of trials, and the mean time to goal of the successes in [s]."""

    successes: int
    trials: int
    time_to_goal_s: float | None


@dataclass(frozen=True)
class Source:
    """A deploy run or a study as compare sees it.

    Attributes:
        path: the report.json or results.json read.
        task: the task's name.
        settings: the trial settings it recorded (trials per pose, timeout_s, stall_s); one it did not is absent.
        minutes: each shard's demo minutes.
        trials: every trial's outcome by key; None where only counts were kept.
        cells: each deployment's counts (from `trials` where they were kept).
        rule: the decision rule a lever study stored before it ran (lab/rule.py; None: none).
    """

    path: Path
    task: str
    settings: dict[str, Any]
    minutes: dict[str, float]
    trials: dict[TrialKey, Outcome] | None
    cells: dict[CellKey, Cell]
    rule: dict[str, Any] | None = None


def read_source(path: Path) -> Source:
    """The deploy run or study at `path`: its directory, or its report.json or results.json.

    Raises:
        LabError: no such file, or neither file in the directory.
    """
    path = Path(path)
    file = path if path.is_file() else next((path / f for f in (DEPLOY_FILE, STUDY_FILE) if (path / f).exists()), None)
    if file is None:
        raise LabError(f"{path} is neither a deploy run (its {DEPLOY_FILE}) nor a study (its {STUDY_FILE})")
    data = _load(file)
    if data.get("kind") == "demotape.deploy" or file.name == DEPLOY_FILE:
        return _deploy_source(file, data, seed=_config(data).get("seed", 0), shard=None)
    if "rows" not in data:
        raise LabError(f"{file} is neither a deploy report nor a study's results")
    return _study_source(file, data)


def _load(file: Path) -> dict[str, Any]:
    try:
        return dict(json.loads(file.read_text()))
    except (OSError, ValueError) as err:
        raise LabError(f"{file} does not read as JSON: {err}") from None


def _config(report: dict[str, Any]) -> dict[str, Any]:
    return dict(report.get("config") or {})


def _deploy_source(file: Path, report: dict[str, Any], seed: int, shard: str | None) -> Source:
    config = _config(report)
    poses = "default" if config.get("poses") is None else Path(str(config["poses"])).stem
    conditions = None if config.get("conditions") is None else condition_set_name(str(config["conditions"]))
    trials = {}
    for t in report.get("trials", []):
        cell = CellKey(seed, shard, poses, conditions if t.get("condition") else None, t.get("condition"))
        trials[TrialKey(cell, t["pose"], int(t["trial"]))] = _outcome(t)
    settings = {"trials": config.get("trials"), "timeout_s": config.get("timeout_s"), "stall_s": config.get("stall_s")}
    task = report.get("task") or {}
    name = task.get("name") if isinstance(task, dict) else str(task)
    return Source(file, str(name or config.get("task")), settings, {}, trials, cells_of(trials))


def _outcome(t: dict[str, Any]) -> Outcome:
    return Outcome(bool(t["success"]), t.get("final_offset_m"), t.get("time_to_goal_s"))


def _study_source(file: Path, results: dict[str, Any]) -> Source:
    rows = results["rows"]
    minutes = {r["name"]: float(r["minutes"]) for r in rows}
    settings = {"trials": results.get("trials_per_pose")}
    settings.update({k: results[k] for k in ("timeout_s", "stall_s") if k in results})
    trials = _study_trials(file, results)
    cells = cells_of(trials) if trials is not None else _study_cells(rows)
    return Source(file, _study_task(results, minutes), settings, minutes, trials, cells, results.get("rule"))


def _study_task(results: dict[str, Any], minutes: dict[str, float]) -> str:
    """The study's task name: its `task` unless that is a spec file's path, then the name its shards carry
    (TASK-MINUTES); older results name no task (the cup's)."""
    task = results.get("task")
    if isinstance(task, dict):
        return str(task["name"])
    if task and not (str(task).endswith(".toml") or "/" in str(task)):
        return str(task)
    names = {re.sub(rf"-{m:g}$", "", shard) for shard, m in minutes.items()}
    return names.pop() if len(names) == 1 else str(task or "cup")


def _study_trials(file: Path, results: dict[str, Any]) -> dict[TrialKey, Outcome] | None:
    """Every trial's outcome: results.json's `trials` (format 2) or its deploy/ folder's reports; None without
    either."""
    if results.get("trials"):
        return {
            TrialKey(
                CellKey(int(t["seed"]), t["shard"], t["poses"], t.get("condition_set"), t.get("condition")),
                t["pose"],
                int(t["trial"]),
            ): _outcome(t)
            for t in results["trials"]
        }
    reports = sorted((file.parent / "deploy").glob(f"*/seed-*/*/{DEPLOY_FILE}"))
    if not reports:
        return None
    trials: dict[TrialKey, Outcome] = {}
    for report in reports:
        shard, seed = report.parts[-4], int(report.parts[-3].removeprefix("seed-"))
        trials.update(_deploy_source(report, _load(report), seed, shard).trials or {})
    return trials


def _study_cells(rows: list[dict[str, Any]]) -> dict[CellKey, Cell]:
    """The counts per training seed of each shard's pose sets and, under condition sets (deployed from the
    default poses), of each condition."""
    cells: dict[CellKey, Cell] = {}
    for row in rows:
        for s in row.get("seeds", []):
            for poses in ("default", "holdout"):
                if poses in s:
                    cells[CellKey(int(s["seed"]), row["name"], poses, None, None)] = _cell(s[poses])
            for name, got in s.get("conditions", {}).items():
                for condition, c in got["per_condition"].items():
                    cells[CellKey(int(s["seed"]), row["name"], "default", name, condition)] = _cell(c)
    return cells


def _cell(c: dict[str, Any]) -> Cell:
    return Cell(int(c["successes"]), int(c["trials"]), c.get("mean_time_to_goal_s"))


def cells_of(trials: dict[TrialKey, Outcome]) -> dict[CellKey, Cell]:
    """The counts of each deployment in `trials`."""
    grouped: dict[CellKey, list[Outcome]] = {}
    for key, outcome in trials.items():
        grouped.setdefault(key.cell, []).append(outcome)
    cells: dict[CellKey, Cell] = {}
    for cell, got in grouped.items():
        times = [o.time_to_goal_s for o in got if o.success and o.time_to_goal_s is not None]
        cells[cell] = Cell(sum(o.success for o in got), len(got), sum(times) / len(times) if times else None)
    return cells
