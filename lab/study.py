"""`demotape experiment`: the paper's whole study in the sim, one command, resumable and reproducible.

1. record 20 minutes (session clock) of scripted-teacher demonstrations;
2. slice cup-4 ... cup-20;
3. train one policy per shard and training seed (or an ensemble of `members` runs per seed, `_study_train.py`);
4. deploy each from the 9 start poses x 2 trials, and the policies of the largest shards also from a second,
   held-out pose set (never used to choose a setting) and, with `conditions`, from the first pose set under
   each condition of each condition set;
5. write results.md (the Table I analog, success per shard as mean and range over the seeds beside the
   paper's, a table per condition set, and the wall time of every stage), results.json and
   success_vs_minutes.png.
A rerun skips every stage whose outputs are complete (a training run interrupted mid-way resumes). Every
random choice comes from `seed` (the recording, the split, each training seed, each trial), never from a
session id or the clock: the same command gives the same study, trial for trial.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.recorder import RecordConfig, record_session
from demotape.robot import TaskError, TeacherConfig, load_task

from ._dagger import run_dagger
from ._sim_trial import refuse_teacher_takeover, refuse_unreachable, unreachable_starts
from ._stage_report import stage_outcome, stages_over_seeds
from ._stages import Stages
from ._study_baseline import against_baseline, take_rule
from ._study_conditions import check_conditions, condition_cells, condition_outcome, over_seeds
from ._study_report import trial_outcomes, write_results
from ._study_train import plan_training, trained, weights
from ._trials import trial_tasks
from .conditions import load_conditions
from .config import DeployConfig, ExperimentConfig, condition_set_name
from .errors import LabError
from .executor.jobs import Failed, Job, Need
from .executor.run import run_tasks
from .poses import load_poses


def _task(config: ExperimentConfig) -> Any:
    """The study's task (`robot.Task`), or a LabError naming what is wrong with its spec."""
    try:
        return load_task(config.task)
    except TaskError as err:
        raise LabError(str(err)) from err


def _record(config: ExperimentConfig, tasks: list[Job], say: Callable[[str], None]) -> Path | Need:
    folder = config.out_dir / "recordings"
    done = sorted(folder.glob("teleop-*.mcap")) if folder.exists() else []
    if done:
        say(f"1/5 recording: done ({done[0].name})")
        return done[0]
    note = f"1/5 recording {max(config.minutes):g} minutes of demonstrations"
    tasks.append(Job("record", _record_task, (config,), stage="record", note=note))
    return Need("record")


def _record_task(config: ExperimentConfig, *, say: Callable[[str], None]) -> Path:
    folder = config.out_dir / "recordings"
    for stale in folder.glob("*.part") if folder.exists() else []:
        stale.unlink()  # a killed recording: start the session over, the study needs it whole
    teacher = TeacherConfig(perturb=config.settings().perturb)
    record = RecordConfig(
        out_dir=folder, minutes=max(config.minutes), seed=config.seed, teacher=teacher, task=config.task
    )
    return record_session(record).path


def _slice(config: ExperimentConfig, session: Path | Need, tasks: list[Job], say: Callable[[str], None]) -> list[Path]:
    folder = config.out_dir / "shards"
    # The names depend on the settings, not on the session (which may not be recorded yet).
    name = _task(config).name
    names = [
        SliceConfig((Path("session.mcap"),), folder, config.minutes, name=name).shard_name(m) for m in config.minutes
    ]
    paths = [folder / n for n in names]
    if all((p / "manifest.json").exists() for p in paths):
        say("2/5 slicing: done")
        return paths
    note = f"2/5 slicing {', '.join(names)} at {config.settings().fps:g} images per recorded second"
    tasks.append(Job("slice", _slice_task, (config, session), stage="slice", note=note))
    return paths


def _slice_task(config: ExperimentConfig, session: Path, *, say: Callable[[str], None]) -> None:
    s = config.settings()
    sliced = SliceConfig(
        (session,),
        config.out_dir / "shards",
        config.minutes,
        fps=s.fps,
        seed=config.seed,
        force=True,
        name=_task(config).name,
    )
    slice_sessions(sliced, warn=lambda line: say(f"    warning: {line}"))


def _deploy(
    config: ExperimentConfig,
    model: Path | Need,
    name: str,
    seed: int,
    poses: Path | str | None,
    tasks: list[Job],
    say: Callable[[str], None],
    conditions: str | None = None,
) -> dict[str, Any] | Need:
    """A deployment's report if it is done, else its tasks added to `tasks`; under `conditions` (a condition
    set), each condition's trials, in deploy/SHARD/seed-N/conditions-SET."""
    pose_set = "default" if poses is None else Path(str(poses)).stem
    where = pose_set if conditions is None else f"conditions-{condition_set_name(conditions)}"
    folder = config.out_dir / "deploy" / name / f"seed-{seed}" / where
    report = folder / "report.json"
    label = f"{name} seed {seed}, {pose_set} poses"
    if conditions is not None:
        label += f" under conditions {condition_set_name(conditions)}"
    if report.exists():
        done = dict(json.loads(report.read_text()))
        _same_trials(config, report, done.get("config", {}))
        say(f"4/5 deploying {label}: done")
        return done
    for old in folder.glob("deploy-*.mcap*") if folder.exists() else []:
        old.unlink()  # trials of an interrupted deployment are rerun whole
    folder.mkdir(parents=True, exist_ok=True)
    policy = model if isinstance(model, Path) else weights(config, name, seed)
    deploy_config = DeployConfig(
        policy,
        folder,
        trials=config.trials,
        poses=poses,
        timeout_s=config.timeout_s,
        stall_s=config.stall_s,
        seed=seed,
        camera_size=224,
        task=config.task,
        conditions=conditions,
        **config.settings().deploy_fields(),
    )
    key = f"deploy/{name}/seed-{seed}/{where}"
    note = f"4/5 deploying {label}: {config.trials} trials per pose" + ("" if conditions is None else " and condition")
    # A trial on a worker gets 1 core and 1 thread; here it keeps this process's threads, as it always did.
    threads = None if config.executor.inline() else 1
    task = _task(config)
    pose_list = load_poses(poses, task)
    under = None if conditions is None else load_conditions(conditions, task)
    tasks += trial_tasks(deploy_config, pose_list, key, threads, model, note, clean=True, conditions=under)
    return Need(key)


def _same_trials(config: ExperimentConfig, report: Path, ran: dict[str, Any]) -> None:
    """Refuses a finished deployment whose trials ran under other settings than this study asks (a resumed
    study with another --trials, --timeout or --stall would otherwise mix two rules in one table)."""
    asked = {"trials": config.trials, "timeout_s": config.timeout_s, "stall_s": config.stall_s}
    had = {"trials": ran.get("trials"), "timeout_s": ran.get("timeout_s"), "stall_s": ran.get("stall_s")}
    differ = [f"{k} {had[k]} (asked {asked[k]})" for k in asked if had[k] != asked[k]]
    if differ:
        raise LabError(
            f"{report} was deployed with {', '.join(differ)}: run the study with those settings, or remove "
            f"{report.parent} to deploy it again"
        )


def _row(shard_path: Path, minutes: float, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One shard's line of results: its data, each seed's outcome, and the totals over the seeds (images
    and recorded_s None where the recording or the slicing failed on a worker)."""
    meta = Shard(shard_path).meta if (shard_path / "manifest.json").exists() else None
    row: dict[str, Any] = {
        "name": shard_path.name,
        "minutes": minutes,
        "images": None if meta is None else meta.frames,
        "recorded_s": None if meta is None else meta.recorded_seconds,
        "seeds": runs,
    }
    for key in ("default", "holdout"):
        cell = over_seeds([r[key] for r in runs if key in r])
        if cell:
            row[key] = cell
    if any("conditions" in r for r in runs):
        row["conditions"] = condition_cells(runs)
    if any("stages" in r for r in runs):  # a staged task's success per stage (nothing without stages)
        row["stages"] = stages_over_seeds(runs)
    return row


# Shard index, seed, pose set ("default", "holdout") or "conditions/SET", its report or task.
Planned = tuple[int, int, str, dict[str, Any] | Need]


def plan(config: ExperimentConfig, say: Callable[[str], None] = print) -> tuple[list[Job], list[Path], list[Planned]]:
    """The study's tasks still to run, in the order one process runs them (what is done is said and left
    out), the shard paths, and where each deployment's report comes from."""
    tasks: list[Job] = []
    session = _record(config, tasks, say)
    shards = _slice(config, session, tasks, say)
    planned: list[Planned] = []
    for i, (shard_path, minutes) in enumerate(zip(shards, config.minutes, strict=True)):
        for seed in config.train_seeds():
            model = plan_training(config, shard_path, seed, tasks, say)
            for key, poses in (("default", config.poses), ("holdout", config.holdout_poses)):
                if key == "holdout" and (poses is None or minutes not in config.holdout_minutes):
                    continue
                planned.append((i, seed, key, _deploy(config, model, shard_path.name, seed, poses, tasks, say)))
            for ref in config.conditions if minutes in config.holdout_minutes else ():
                report = _deploy(config, model, shard_path.name, seed, config.poses, tasks, say, ref)
                planned.append((i, seed, f"conditions/{condition_set_name(ref)}", report))
    return tasks, shards, planned


def _check_starts(config: ExperimentConfig) -> None:
    """Every deployment's start, with its trial's noise, has a joint solution: refused before anything is
    recorded, not at the first deployment after the first training (a few seconds)."""
    task = _task(config)
    lines = []
    for poses in (config.poses, config.holdout_poses) if config.holdout_poses is not None else (config.poses,):
        pose_list = load_poses(poses, task)
        for seed in config.train_seeds():
            lines += unreachable_starts(task, pose_list, seed, config.trials)
    refuse_unreachable(lines)


def experiment(config: ExperimentConfig, say: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Runs (or resumes) the study; returns one row per shard (images, each seed's success, the totals).
    A task that fails twice on a worker (ray, or local processes) is reported in results.md and results.json
    with its error, and the shards and seeds it leaves out have no result there; in this process it raises."""
    started = time.monotonic()
    if config.dagger:
        refuse_teacher_takeover(_task(config))  # before anything is recorded, not after the first training
    condition_sets = check_conditions(config, _task(config))  # a bad spec or condition: refused before writing
    _check_starts(config)
    config.out_dir.mkdir(parents=True, exist_ok=True)
    rule = take_rule(config)  # before the first stage: the rule came before the result
    stages = Stages(config.out_dir)
    tasks, shards, planned = plan(config, say)
    results: dict[str, Any] = {}

    def done(task: Job, result: Any, seconds: float) -> None:
        results[task.key] = result
        if task.stage:
            stages.add(task.stage, seconds)
        if task.stage == task.key and not config.executor.inline():
            say(f"    done: {task.key} ({stages.times[task.key]:.0f} s)")

    failed = run_tasks(tasks, config.executor, done, say)
    rows, trials = [], []
    for i, (shard_path, minutes) in enumerate(zip(shards, config.minutes, strict=True)):
        runs = []
        for seed in config.train_seeds():
            outcome: dict[str, Any] = {"seed": seed, "policy": str(weights(config, shard_path.name, seed))}
            for n, s, key, report in planned:
                got = results.get(report.key) if isinstance(report, Need) else report
                if (n, s) == (i, seed) and got is not None:
                    trials += trial_outcomes(shard_path.name, seed, key, got)
                if (n, s) == (i, seed) and got is not None and key.startswith("conditions/"):
                    outcome.setdefault("conditions", {})[key.split("/", 1)[1]] = condition_outcome(got)
                elif (n, s) == (i, seed) and got is not None:
                    outcome[key] = got["overall"]
                    if (per_stage := stage_outcome(got)) is not None:
                        outcome.setdefault("stages", {})[key] = per_stage
            runs.append(outcome)
        rows.append(_row(shard_path, minutes, runs))
    dagger_rows = _dagger_rounds(config, shards, stages, say) if config.dagger else []
    say("5/5 writing results.md, results.json, success_vs_minutes.png")
    wall_s = time.monotonic() - started
    written = (config, rows, stages.times, dagger_rows, _failures(failed), condition_sets, wall_s, trials)
    write_results(*written, rule=rule)
    if config.baseline is not None:  # compared once results.json is there: compare reads it
        write_results(*written, rule=rule, baseline=against_baseline(config, rule))
    return rows


def _dagger_rounds(
    config: ExperimentConfig, shards: list[Path], stages: Stages, say: Callable[[str], None]
) -> list[dict[str, Any]]:
    """The DAgger rounds of every shard and seed whose training is done, after the graph: each round needs
    the one before, so they run one after another here (their evaluations on the study's executor)."""
    rows: list[dict[str, Any]] = []
    for shard_path, minutes in zip(shards, config.minutes, strict=True):
        if config.dagger_minutes and minutes not in config.dagger_minutes:
            continue
        for seed in config.train_seeds():
            if not trained(config, shard_path.name, seed):
                continue  # its training failed on a worker: listed under the failed tasks

            def evaluate(m: Path, name: str, poses: Path | str | None, seed: int = seed) -> dict[str, Any]:
                return _deploy_now(config, m, name, seed, poses, stages, say)

            model = weights(config, shard_path.name, seed)
            rows += run_dagger(config, shard_path, minutes, seed, model, stages, say, evaluate)
    return rows


def _deploy_now(
    config: ExperimentConfig,
    model: Path,
    name: str,
    seed: int,
    poses: Path | str | None,
    stages: Stages,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """One deployment planned and run at once on the study's executor; its report."""
    tasks: list[Job] = []
    report = _deploy(config, model, name, seed, poses, tasks, say)
    if not isinstance(report, Need):
        return report
    results: dict[str, Any] = {}

    def done(task: Job, result: Any, seconds: float) -> None:
        results[task.key] = result
        if task.stage:
            stages.add(task.stage, seconds)

    failed = run_tasks(tasks, config.executor, done, say)
    if failed:
        raise LabError(f"{failed[0].key} failed twice: {failed[0].error}")
    return dict(results[report.key])


def _failures(failed: list[Failed]) -> list[dict[str, str]]:
    """The failed tasks, their trials folded into their deployment (one line per deployment)."""
    out: dict[str, str] = {}
    for f in failed:
        key = f.key if f.key.startswith(("record", "slice", "train", "ensemble")) else "/".join(f.key.split("/")[:4])
        out.setdefault(key, f.error if key == f.key else f"{f.key.split('/', 4)[-1]}: {f.error}")
    return [{"task": k, "error": e} for k, e in out.items()]
