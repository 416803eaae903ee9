"""Deployment trials as tasks (`_executor.py`): one task per trial, then one that writes the report.

Trials are independent and seeded per (seed, pose, trial), so where and in what order they run changes
nothing. A worker keeps the last policy it loaded, so the trials of one policy on one worker load it once.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from demotape.robot.task import StartPose

from ._deploy_report import finish
from ._policy import DeployedPolicy, deploy_task
from ._sim_trial import TrialResult, run_trial
from .conditions import Condition
from .config import DeployConfig
from .executor.jobs import Job, Need

# The last policy this process loaded, by its file and threads.
_LOADED: dict[tuple[str, str, int, int], DeployedPolicy] = {}


def _key(config: DeployConfig) -> tuple[str, str, int, int]:
    import torch

    # ONNX Runtime's session takes torch's thread count when loaded (trainer/policy.py), so it is in the key.
    return str(config.policy), config.runtime, torch.get_num_threads(), Path(config.policy).stat().st_mtime_ns


def remember(config: DeployConfig, policy: DeployedPolicy) -> None:
    """Keeps a policy this process loaded already, so trials run here do not load it again."""
    _LOADED.clear()
    _LOADED[_key(config)] = policy


def _policy(config: DeployConfig) -> DeployedPolicy:
    key = _key(config)
    if key not in _LOADED:
        from demotape.trainer import Policy

        remember(config, Policy.load(config.policy, runtime=config.runtime))
    return _LOADED[key]


@dataclass(frozen=True)
class TrialSpec:
    """One deployment trial, what a trial task runs (it travels to a worker process or a Ray node pickled).

    Attributes:
        config: the deployment.
        pose: the start pose.
        trial: the trial's number at that pose (it seeds the start's noise).
        condition: the scene change the trial runs under, or None.
    """

    config: DeployConfig
    pose: StartPose
    trial: int
    condition: Condition | None = None


def trial_spec(task: Job) -> TrialSpec:
    """The trial a task of `trial_tasks` runs."""
    spec = task.args[0]
    assert isinstance(spec, TrialSpec), task.key
    return spec


def trial_task(spec: TrialSpec, policy: Path | None = None, *, say: Any) -> TrialResult:
    """One trial; `policy` (the result of its training task) replaces the config's policy where given."""
    config = spec.config if policy is None else replace(spec.config, policy=Path(policy))
    return run_trial(config, _policy(config), spec.pose, spec.trial, condition=spec.condition)


def report_task(
    config: DeployConfig,
    poses: list[StartPose],
    *results: TrialResult,
    say: Any,
    clean: bool = False,
    conditions: list[Condition] | None = None,
) -> dict[str, Any]:
    """Writes out_dir/report.json from the trials' results (success per condition too, under `conditions`);
    with `clean`, first removes the trial files of attempts that did not finish (a worker killed mid-trial) so
    the folder holds the report's trials only."""
    if clean:
        kept = {Path(r.path).name for r in results if r.path is not None}
        for stray in config.out_dir.glob("deploy-*.mcap*"):
            if stray.name not in kept:
                stray.unlink()
    return finish(config, deploy_task(config, _policy(config)), poses, list(results), conditions)


def trial_order(
    poses: list[StartPose], trials: int, conditions: list[Condition] | None = None
) -> list[tuple[Condition | None, StartPose, int]]:
    """A deployment's trials in its order, as (condition, pose, trial): each condition in turn (None: none),
    each pose, its trials 0 .. trials - 1. The Gymnasium env's episodes run in this order, so its episode k
    is deploy's trial k."""
    return [
        (c, pose, k) for c in ([None] if conditions is None else conditions) for pose in poses for k in range(trials)
    ]


def trial_tasks(
    config: DeployConfig,
    poses: list[StartPose],
    name: str,
    threads: int | None,
    policy: Path | Need | None = None,
    note: str | None = None,
    clean: bool = False,
    conditions: list[Condition] | None = None,
) -> list[Job]:
    """Every (pose, trial) of `config` as a task of 1 core and `threads` inference threads, then the report
    task `name` (also each trial's stage); `policy` is the trained weights (or the task that makes them).
    With `conditions`, every (condition, pose, trial), keyed `name/CONDITION/POSE/TRIAL`."""
    trials = [
        Job(
            f"{name}/{'' if condition is None else condition.name + '/'}{pose.name}/{k}",
            trial_task,
            # The policy apart: a Need (the training task's result) is resolved only as a task's own argument.
            (TrialSpec(config=config, pose=pose, trial=k, condition=condition), policy),
            stage=name,
            threads=threads,
            note=note if not n else None,
        )
        for n, (condition, pose, k) in enumerate(trial_order(poses, config.trials, conditions))
    ]
    needs = tuple(Need(t.key) for t in trials)
    if conditions is None:
        report = Job(name, _report_clean if clean else report_task, (config, poses, *needs))
    else:
        report = Job(name, _report_conditions, (config, poses, conditions, clean, *needs))
    return [*trials, replace(report, stage=name)]


def _report_clean(config: DeployConfig, poses: list[StartPose], *results: TrialResult, say: Any) -> dict[str, Any]:
    return report_task(config, poses, *results, say=say, clean=True)


def _report_conditions(
    config: DeployConfig,
    poses: list[StartPose],
    conditions: list[Condition],
    clean: bool,
    *results: TrialResult,
    say: Any,
) -> dict[str, Any]:
    return report_task(config, poses, *results, say=say, clean=clean, conditions=conditions)
