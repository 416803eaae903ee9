"""A deployment's report.json: success and time to goal per pose and overall, and every trial's outcome."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from demotape._io import write_text_atomic
from demotape.robot import Task as TaskSpec

from ._sim_trial import TrialResult
from .config import DeployConfig


def finish(
    config: DeployConfig, task: TaskSpec, poses: list[dict[str, Any]], results: list[TrialResult]
) -> dict[str, Any]:
    """The report of `results` (in any order) in pose and trial order, written to out_dir/report.json."""
    order = {(p["name"], t): k * config.trials + t for k, p in enumerate(poses) for t in range(config.trials)}
    report = _report(config, task, poses, sorted(results, key=lambda r: order[(r.pose, r.trial)]))
    write_text_atomic(config.out_dir / "report.json", json.dumps(report, indent=2) + "\n")
    return report


def _report(
    config: DeployConfig, task: TaskSpec, poses: list[dict[str, Any]], results: list[TrialResult]
) -> dict[str, Any]:
    def summary(rs: list[TrialResult]) -> dict[str, Any]:
        times = [r.time_to_goal_s for r in rs if r.time_to_goal_s is not None]
        return {
            "trials": len(rs),
            "successes": sum(r.success for r in rs),
            "success_rate": sum(r.success for r in rs) / len(rs) if rs else None,
            "mean_time_to_goal_s": float(np.mean(times)) if times else None,
        }

    return {
        "format_version": 1,
        "kind": "demotape.deploy",
        "config": config.to_dict(),
        "task": {"name": task.name, "digest": task.digest()},
        "overall": {
            **summary(results),
            "loop_hz_median": float(np.median([r.loop_hz for r in results])),
            "takeovers": sum(r.takeovers for r in results),
            "takeover_s": sum(r.takeover_s for r in results),
            "trials_with_takeover": sum(r.takeovers > 0 for r in results),
        },
        "poses": [{"pose": p["name"], **summary([r for r in results if r.pose == p["name"]])} for p in poses],
        "trials": [{**r._asdict(), "path": str(r.path)} for r in results],
    }
