"""A study's deployments under condition sets (`experiment --conditions`): the sets checked before anything is
written, each deployment's success per condition, and its totals over the seeds (results.md's table: _study_report)."""

from __future__ import annotations

from typing import Any

from demotape.robot import Task as TaskSpec

from .conditions import load_conditions
from .config import ExperimentConfig, condition_set_name
from .stats import interval_field


def check_conditions(config: ExperimentConfig, task: TaskSpec) -> list[dict[str, Any]]:
    """Each condition set of the study as results.json's `condition_sets` entry: its name, what named it, its
    conditions' names and descriptions.

    Raises:
        LabError: a set, condition or file that does not exist or does not read (load_conditions).
    """
    return [
        {
            "name": condition_set_name(ref),
            "ref": ref,
            "conditions": [{"name": c.name, "description": c.description} for c in load_conditions(ref, task)],
        }
        for ref in config.conditions
    ]


def _summary(cell: dict[str, Any]) -> dict[str, Any]:
    keys = ("trials", "successes", "success_rate", "mean_time_to_goal_s")
    return {k: cell[k] for k in keys}


def condition_outcome(report: dict[str, Any]) -> dict[str, Any]:
    """One seed's deployment under a condition set: success over all its conditions and per condition."""
    per = {c["condition"]: _summary(c) for c in report["conditions"]}
    return {"overall": _summary(report["overall"]), "per_condition": per}


def over_seeds(cells: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Successes and trials summed over the seeds with their 95% Wilson interval, the success rate's mean and
    range over the seeds (None: no seed)."""
    rates = [c["success_rate"] for c in cells]
    if not rates:
        return None
    successes, trials = sum(c["successes"] for c in cells), sum(c["trials"] for c in cells)
    return {
        "successes": successes,
        "trials": trials,
        "interval_95": interval_field(successes, trials),
        "success_rate_mean": sum(rates) / len(rates),
        "success_rate_min": min(rates),
        "success_rate_max": max(rates),
    }


def condition_cells(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """A shard's line per condition set: over the seeds, all the set's conditions and each condition."""
    out: dict[str, Any] = {}
    names = list(dict.fromkeys(name for r in runs for name in r.get("conditions", {})))
    for name in names:
        got = [r["conditions"][name] for r in runs if name in r.get("conditions", {})]
        conditions = list(dict.fromkeys(c for g in got for c in g["per_condition"]))
        out[name] = {
            "overall": over_seeds([g["overall"] for g in got]),
            "per_condition": {
                c: over_seeds([g["per_condition"][c] for g in got if c in g["per_condition"]]) for c in conditions
            },
        }
    return out
