"""`demotape experiment`: the paper's whole study in the sim, one command, resumable and reproducible.

1. record 20 minutes (session clock) of scripted-teacher demonstrations;
2. slice cup-4 ... cup-20;
3. train one policy per shard and training seed;
4. deploy each from the 9 start poses x 2 trials, and the policies of the largest shards also from a second,
   held-out pose set (never used to choose a setting);
5. write results.md (the Table I analog, success per shard as mean and range over the seeds beside the
   paper's, and the wall time of every stage), results.json and success_vs_minutes.png.
A rerun skips every stage whose outputs are complete (a training run interrupted mid-way resumes). Every
random choice comes from `seed` (the recording, the split, each training seed, each trial), never from a
session id or the clock: the same command gives the same study, trial for trial.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic
from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.recorder import RecordConfig, record_session
from demotape.robot import TeacherConfig
from demotape.trainer import TrainConfig, train

from ._executor import ExecutorConfig, Failed, Need, Task, run_tasks
from ._study_report import write_results
from ._trials import trial_tasks
from .deploy import DeployConfig
from .errors import PlayerError
from .poses import load_poses

STAGES = "stages.json"
# The Preset fields that are TrainConfig fields of the same name and meaning.
TRAIN_FIELDS = (
    "epochs",
    "batch_size",
    "lr",
    "image_size",
    "base_width",
    "output_stride",
    "precision",
    "target_scale",
    "rotate90",
)


@dataclass(frozen=True)
class Preset:
    """Settings of a study preset.

    Attributes:
        image_size: policy input [px].
        epochs: training epochs per shard.
        batch_size: training batch size.
        fps: slice rate per second of recorded time; 15.5 keeps Table I's image counts with DART demos.
        lr: learning rate.
        perturb: the teacher's DART push during demos (fraction of full stick; 0 = off).
        checkpoint: which weights each shard deploys: "last" (the final epoch) or "best" (lowest validation
            loss). With a few held-out demos the validation minimum is noisy and often an early, undertrained
            epoch; the final one gives every shard the same training.
        base_width: the ResNet-18 trunk's width (64 is the paper's; see docs/results for the fast preset's 32).
        output_stride: the trunk's downsampling (16: layer4 dilated, twice the feature map's side).
        precision: "fp32" or "bf16" (autocast).
        target_scale: "axis" or "group" target normalisation (see TrainConfig).
        rotate90: the quarter-turn augmentation (see TrainConfig).
    """

    image_size: int
    epochs: int
    batch_size: int = 32
    fps: float = 15.5
    lr: float = 1e-3
    perturb: float = 0.3
    checkpoint: str = "last"
    base_width: int = 64
    output_stride: int = 32
    precision: str = "fp32"
    target_scale: str = "axis"
    rotate90: bool = False

    def __post_init__(self) -> None:
        if self.checkpoint not in ("last", "best"):
            raise PlayerError(f"Preset.checkpoint must be 'last' or 'best', got {self.checkpoint!r}")

    def train_config(self, shard: Path, out_dir: Path, **changes: Any) -> TrainConfig:
        """The TrainConfig of this recipe (images cached: every epoch after the first skips the decode);
        `changes` are TrainConfig fields to set besides (seed, resume, or another epochs or image size)."""
        recipe = {k: getattr(self, k) for k in TRAIN_FIELDS}
        return TrainConfig(shard, out_dir, **{**recipe, "cache_images": True, **changes})


PRESETS = {
    # About 13 minutes per training seed, plus 2 to record, on a 2-core CPU (docs/results/results.md: what
    # each setting did, measured). 96 px through a half-width ResNet-18 with layer4 dilated keeps a 6 x 6
    # feature map; the quarter-turn augmentation is what took cup-16 from 12/18 to 18/18.
    "fast": Preset(
        image_size=96,
        epochs=20,
        base_width=32,
        output_stride=16,
        precision="bf16",
        target_scale="group",
        rotate90=True,
    ),
    # As the paper: 224 px, the full ResNet-18 (7 x 7 cells), 30 epochs; meant for a GPU.
    "paper": Preset(image_size=224, epochs=30, fps=16.6, perturb=0.0),
}


@dataclass(frozen=True)
class ExperimentConfig:
    """Settings of `demotape experiment`.

    Attributes:
        out_dir: the study directory (recordings/, shards/, runs/, deploy/, results.*, stages.json).
        preset: "fast" or "paper".
        minutes: the shards' demo minutes.
        poses: deployment start poses: a pose file, or a named set ("default"; None is "default").
        trials: trials per pose.
        timeout_s: session seconds per trial.
        seed: seeds the teacher, the split, training (seed, seed + 1, ... for `seeds` runs) and trial noise.
        seeds: training runs per shard, each with its own seed: the spread of the success rate over them is
            the error bar a single run cannot give.
        holdout_poses: a second pose set the shards in `holdout_minutes` are also deployed from (None: none).
        holdout_minutes: which shards are deployed from `holdout_poses` too.
        overrides: Preset fields to change.
        dagger: HG-DAgger rounds after each shard's first training (0: none; player/_dagger.py).
        dagger_trials: collection trials per round (one per start pose drawn like the demos').
        dagger_minutes: the shards DAgger starts from (empty: all).
        correction_weight: how many times a correction row counts in DAgger retraining (TrainConfig).
        executor: where the stages run (this process, local processes, or Ray) and what each asks for.
    """

    out_dir: Path
    preset: str = "fast"
    minutes: tuple[float, ...] = (4.0, 8.0, 12.0, 16.0, 20.0)
    poses: Path | str | None = None
    trials: int = 2
    timeout_s: float = 60.0
    seed: int = 0
    seeds: int = 1
    holdout_poses: Path | str | None = "holdout"
    holdout_minutes: tuple[float, ...] = (16.0, 20.0)
    overrides: dict[str, Any] = field(default_factory=dict)
    dagger: int = 0
    dagger_trials: int = 18
    dagger_minutes: tuple[float, ...] = ()
    correction_weight: float = 1.0
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise PlayerError(f"unknown preset {self.preset!r}; choose from {', '.join(PRESETS)}")
        if self.seeds < 1:
            raise PlayerError(f"ExperimentConfig.seeds must be >= 1, got {self.seeds}")
        if self.dagger < 0 or self.dagger_trials < 1:
            raise PlayerError("ExperimentConfig.dagger must be >= 0 and dagger_trials >= 1")
        if any(m not in self.minutes for m in self.dagger_minutes):
            raise PlayerError(f"ExperimentConfig.dagger_minutes {self.dagger_minutes} must be among {self.minutes}")

    def settings(self) -> Preset:
        """The preset with any overrides applied."""
        return Preset(**{**asdict(PRESETS[self.preset]), **self.overrides})

    def train_seeds(self) -> list[int]:
        """The training seeds: seed, seed + 1, ..."""
        return [self.seed + k for k in range(self.seeds)]


class _Stages:
    """Wall time of every stage, kept in out_dir/stages.json so a resumed study keeps its earlier times. A
    deployment's time is its trials' and its report's, summed: what it takes in sequence, wherever it ran."""

    def __init__(self, out: Path) -> None:
        self.path = out / STAGES
        self.times: dict[str, float] = json.loads(self.path.read_text()) if self.path.exists() else {}
        self.timed: set[str] = set()  # the stages timed in this run (a stage run again starts from 0)

    def add(self, name: str, seconds: float) -> None:
        earlier = self.times.get(name, 0.0) if name in self.timed else 0.0
        self.times[name] = round(earlier + seconds, 2)
        self.timed.add(name)
        write_text_atomic(self.path, json.dumps(self.times, indent=2) + "\n")

    def run(self, name: str, work: Callable[[], Any]) -> Any:
        """Runs `work` in this process and times it as stage `name` (the DAgger rounds' steps)."""
        start = time.perf_counter()
        result = work()
        self.times[name] = round(time.perf_counter() - start, 2)
        write_text_atomic(self.path, json.dumps(self.times, indent=2) + "\n")
        return result


def _record(config: ExperimentConfig, tasks: list[Task], say: Callable[[str], None]) -> Path | Need:
    folder = config.out_dir / "recordings"
    done = sorted(folder.glob("teleop-*.mcap")) if folder.exists() else []
    if done:
        say(f"1/5 recording: done ({done[0].name})")
        return done[0]
    note = f"1/5 recording {max(config.minutes):g} minutes of demonstrations"
    tasks.append(Task("record", _record_task, (config,), stage="record", note=note))
    return Need("record")


def _record_task(config: ExperimentConfig, *, say: Callable[[str], None]) -> Path:
    folder = config.out_dir / "recordings"
    for stale in folder.glob("*.part") if folder.exists() else []:
        stale.unlink()  # a killed recording: start the session over, the study needs it whole
    teacher = TeacherConfig(perturb=config.settings().perturb)
    record = RecordConfig(out_dir=folder, minutes=max(config.minutes), seed=config.seed, teacher=teacher)
    return record_session(record).path


def _slice(config: ExperimentConfig, session: Path | Need, tasks: list[Task], say: Callable[[str], None]) -> list[Path]:
    folder = config.out_dir / "shards"
    # The names depend on the settings, not on the session (which may not be recorded yet).
    names = [SliceConfig((Path("session.mcap"),), folder, config.minutes).shard_name(m) for m in config.minutes]
    paths = [folder / n for n in names]
    if all((p / "manifest.json").exists() for p in paths):
        say("2/5 slicing: done")
        return paths
    note = f"2/5 slicing {', '.join(names)} at {config.settings().fps:g} images per recorded second"
    tasks.append(Task("slice", _slice_task, (config, session), stage="slice", note=note))
    return paths


def _slice_task(config: ExperimentConfig, session: Path, *, say: Callable[[str], None]) -> None:
    s = config.settings()
    sliced = SliceConfig((session,), config.out_dir / "shards", config.minutes, fps=s.fps, seed=config.seed, force=True)
    slice_sessions(sliced, warn=lambda line: say(f"    warning: {line}"))


def _weights(config: ExperimentConfig, shard: str, seed: int) -> Path:
    run = config.out_dir / "runs" / shard / f"seed-{seed}"
    return run / ("last.pt" if config.settings().checkpoint == "last" else "model.pt")


def _train(
    config: ExperimentConfig, shard: Path, seed: int, tasks: list[Task], say: Callable[[str], None]
) -> Path | Need:
    state = config.out_dir / "runs" / shard.name / f"seed-{seed}" / "state.json"
    label = f"{shard.name} seed {seed}"
    if state.exists() and json.loads(state.read_text()).get("complete"):
        say(f"3/5 training {label}: done")
        return _weights(config, shard.name, seed)
    s = config.settings()
    resume = (state.parent / "last.pt").exists()
    note = f"3/5 training {label}{' (resuming)' if resume else ''}: {s.epochs} epochs at {s.image_size} px"
    key = f"train/{shard.name}/seed-{seed}"
    threads = config.executor.training_threads()  # its cores too: the threads never outnumber them
    after = tuple(t.key for t in tasks if t.key == "slice")
    train_task = Task(key, _train_task, (config, shard, seed), key, threads, config.executor.train_gpus, threads)
    tasks.append(replace(train_task, after=after, note=note))
    return Need(key)


def _train_task(config: ExperimentConfig, shard: Path, seed: int, *, say: Callable[[str], None]) -> Path:
    run = config.out_dir / "runs" / shard.name / f"seed-{seed}"
    resume = (run / "last.pt").exists()  # here, not when planned: a retried task resumes its first attempt
    train_config = config.settings().train_config(shard, run, seed=seed, resume=resume, force=not resume)
    train(train_config, say=lambda line: say(f"    {line}"))
    write_text_atomic(run / "state.json", json.dumps({"complete": True}))
    return _weights(config, shard.name, seed)


def _deploy(
    config: ExperimentConfig,
    model: Path | Need,
    name: str,
    seed: int,
    poses: Path | str | None,
    tasks: list[Task],
    say: Callable[[str], None],
) -> dict[str, Any] | Need:
    pose_set = "default" if poses is None else Path(str(poses)).stem
    folder = config.out_dir / "deploy" / name / f"seed-{seed}" / pose_set
    report = folder / "report.json"
    label = f"{name} seed {seed}, {pose_set} poses"
    if report.exists():
        say(f"4/5 deploying {label}: done")
        return dict(json.loads(report.read_text()))
    for old in folder.glob("deploy-*.mcap*") if folder.exists() else []:
        old.unlink()  # trials of an interrupted deployment are rerun whole
    folder.mkdir(parents=True, exist_ok=True)
    policy = model if isinstance(model, Path) else _weights(config, name, seed)
    deploy_config = DeployConfig(
        policy, folder, trials=config.trials, poses=poses, timeout_s=config.timeout_s, seed=seed, camera_size=224
    )
    key = f"deploy/{name}/seed-{seed}/{pose_set}"
    note = f"4/5 deploying {label}: {config.trials} trials per pose"
    # A trial on a worker gets 1 core and 1 thread; here it keeps this process's threads, as it always did.
    threads = None if config.executor.inline() else 1
    tasks += trial_tasks(deploy_config, load_poses(poses), key, threads, model, note, clean=True)
    return Need(key)


def _row(shard_path: Path, minutes: float, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One shard's line of results: its data, each seed's outcome, and the totals over the seeds (images
    and recorded_s None where the recording or the slicing failed on a worker)."""
    manifest = Shard(shard_path).manifest if (shard_path / "manifest.json").exists() else {}
    row: dict[str, Any] = {
        "name": shard_path.name,
        "minutes": minutes,
        "images": manifest.get("frames"),
        "recorded_s": manifest.get("recorded_seconds"),
        "seeds": runs,
    }
    for key in ("default", "holdout"):
        rates = [r[key]["success_rate"] for r in runs if key in r]
        if rates:
            row[key] = {
                "successes": sum(r[key]["successes"] for r in runs if key in r),
                "trials": sum(r[key]["trials"] for r in runs if key in r),
                "success_rate_mean": sum(rates) / len(rates),
                "success_rate_min": min(rates),
                "success_rate_max": max(rates),
            }
    return row


Planned = tuple[int, int, str, dict[str, Any] | Need]  # shard index, seed, pose set, its report or task


def plan(config: ExperimentConfig, say: Callable[[str], None] = print) -> tuple[list[Task], list[Path], list[Planned]]:
    """The study's tasks still to run, in the order one process runs them (what is done is said and left
    out), the shard paths, and where each deployment's report comes from."""
    tasks: list[Task] = []
    session = _record(config, tasks, say)
    shards = _slice(config, session, tasks, say)
    planned: list[Planned] = []
    for i, (shard_path, minutes) in enumerate(zip(shards, config.minutes, strict=True)):
        for seed in config.train_seeds():
            model = _train(config, shard_path, seed, tasks, say)
            for key, poses in (("default", config.poses), ("holdout", config.holdout_poses)):
                if key == "holdout" and (poses is None or minutes not in config.holdout_minutes):
                    continue
                planned.append((i, seed, key, _deploy(config, model, shard_path.name, seed, poses, tasks, say)))
    return tasks, shards, planned


def experiment(config: ExperimentConfig, say: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Runs (or resumes) the study; returns one row per shard (images, each seed's success, the totals).
    A task that fails twice on a worker (ray, or local processes) is reported in results.md and results.json
    with its error, and the shards and seeds it leaves out have no result there; in this process it raises."""
    config.out_dir.mkdir(parents=True, exist_ok=True)
    stages = _Stages(config.out_dir)
    tasks, shards, planned = plan(config, say)
    results: dict[str, Any] = {}

    def done(task: Task, result: Any, seconds: float) -> None:
        results[task.key] = result
        if task.stage:
            stages.add(task.stage, seconds)
        if task.stage == task.key and not config.executor.inline():
            say(f"    done: {task.key} ({stages.times[task.key]:.0f} s)")

    failed = run_tasks(tasks, config.executor, done, say)
    rows = []
    for i, (shard_path, minutes) in enumerate(zip(shards, config.minutes, strict=True)):
        runs = []
        for seed in config.train_seeds():
            outcome: dict[str, Any] = {"seed": seed, "policy": str(_weights(config, shard_path.name, seed))}
            for n, s, key, report in planned:
                got = results.get(report.key) if isinstance(report, Need) else report
                if (n, s) == (i, seed) and got is not None:
                    outcome[key] = got["overall"]
            runs.append(outcome)
        rows.append(_row(shard_path, minutes, runs))
    dagger_rows = _dagger_rounds(config, shards, stages, say) if config.dagger else []
    say("5/5 writing results.md, results.json, success_vs_minutes.png")
    write_results(config, rows, stages.times, dagger_rows, _failures(failed))
    return rows


def _dagger_rounds(
    config: ExperimentConfig, shards: list[Path], stages: _Stages, say: Callable[[str], None]
) -> list[dict[str, Any]]:
    """The DAgger rounds of every shard and seed whose training is done, after the graph: each round needs
    the one before, so they run one after another here (their evaluations on the study's executor)."""
    from ._dagger import run_dagger

    rows: list[dict[str, Any]] = []
    for shard_path, minutes in zip(shards, config.minutes, strict=True):
        if config.dagger_minutes and minutes not in config.dagger_minutes:
            continue
        for seed in config.train_seeds():
            state = config.out_dir / "runs" / shard_path.name / f"seed-{seed}" / "state.json"
            if not state.exists():
                continue  # its training failed on a worker: listed under the failed tasks

            def evaluate(m: Path, name: str, poses: Path | str | None, seed: int = seed) -> dict[str, Any]:
                return _deploy_now(config, m, name, seed, poses, stages, say)

            model = _weights(config, shard_path.name, seed)
            rows += run_dagger(config, shard_path, minutes, seed, model, stages, say, evaluate)
    return rows


def _deploy_now(
    config: ExperimentConfig,
    model: Path,
    name: str,
    seed: int,
    poses: Path | str | None,
    stages: _Stages,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """One deployment planned and run at once on the study's executor; its report."""
    tasks: list[Task] = []
    report = _deploy(config, model, name, seed, poses, tasks, say)
    if not isinstance(report, Need):
        return report
    results: dict[str, Any] = {}

    def done(task: Task, result: Any, seconds: float) -> None:
        results[task.key] = result
        if task.stage:
            stages.add(task.stage, seconds)

    failed = run_tasks(tasks, config.executor, done, say)
    if failed:
        raise PlayerError(f"{failed[0].key} failed twice: {failed[0].error}")
    return dict(results[report.key])


def _failures(failed: list[Failed]) -> list[dict[str, str]]:
    """The failed tasks, their trials folded into their deployment (one line per deployment)."""
    out: dict[str, str] = {}
    for f in failed:
        key = f.key if f.key.startswith(("record", "slice", "train")) else "/".join(f.key.split("/")[:4])
        out.setdefault(key, f.error if key == f.key else f"{f.key.split('/', 4)[-1]}: {f.error}")
    return [{"task": k, "error": e} for k, e in out.items()]
