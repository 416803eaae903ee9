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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic
from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.recorder import RecordConfig, record_session
from demotape.robot import TeacherConfig
from demotape.trainer import TrainConfig, train

from ._study_report import write_results
from .deploy import DeployConfig, deploy
from .errors import PlayerError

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
    """Wall time of every stage, kept in out_dir/stages.json so a resumed study keeps its earlier times."""

    def __init__(self, out: Path) -> None:
        self.path = out / STAGES
        self.times: dict[str, float] = json.loads(self.path.read_text()) if self.path.exists() else {}

    def run(self, name: str, work: Callable[[], Any]) -> Any:
        start = time.perf_counter()
        result = work()
        self.times[name] = round(time.perf_counter() - start, 2)
        write_text_atomic(self.path, json.dumps(self.times, indent=2) + "\n")
        return result


def _record(config: ExperimentConfig, stages: _Stages, say: Callable[[str], None]) -> Path:
    folder = config.out_dir / "recordings"
    done = sorted(folder.glob("teleop-*.mcap")) if folder.exists() else []
    if done:
        say(f"1/5 recording: done ({done[0].name})")
        return done[0]
    for stale in folder.glob("*.part") if folder.exists() else []:
        stale.unlink()  # a killed recording: start the session over, the study needs it whole
    say(f"1/5 recording {max(config.minutes):g} minutes of demonstrations")
    teacher = TeacherConfig(perturb=config.settings().perturb)
    record = RecordConfig(out_dir=folder, minutes=max(config.minutes), seed=config.seed, teacher=teacher)
    return Path(stages.run("record", lambda: record_session(record).path))


def _slice(config: ExperimentConfig, session: Path, stages: _Stages, say: Callable[[str], None]) -> list[Path]:
    folder = config.out_dir / "shards"
    names = [SliceConfig((session,), folder, config.minutes).shard_name(m) for m in config.minutes]
    paths = [folder / n for n in names]
    if all((p / "manifest.json").exists() for p in paths):
        say("2/5 slicing: done")
        return paths
    say(f"2/5 slicing {', '.join(names)} at {config.settings().fps:g} images per recorded second")
    sliced = SliceConfig((session,), folder, config.minutes, fps=config.settings().fps, seed=config.seed, force=True)
    stages.run("slice", lambda: slice_sessions(sliced, warn=lambda line: say(f"    warning: {line}")))
    return paths


def _train(config: ExperimentConfig, shard: Path, seed: int, stages: _Stages, say: Callable[[str], None]) -> Path:
    run = config.out_dir / "runs" / shard.name / f"seed-{seed}"
    s = config.settings()
    state = run / "state.json"
    weights = run / ("last.pt" if s.checkpoint == "last" else "model.pt")
    label = f"{shard.name} seed {seed}"
    if state.exists() and json.loads(state.read_text()).get("complete"):
        say(f"3/5 training {label}: done")
        return weights
    resume = (run / "last.pt").exists()
    say(f"3/5 training {label}{' (resuming)' if resume else ''}: {s.epochs} epochs at {s.image_size} px")
    train_config = s.train_config(shard, run, seed=seed, resume=resume, force=not resume)
    stages.run(f"train/{shard.name}/seed-{seed}", lambda: train(train_config, say=lambda line: say(f"    {line}")))
    write_text_atomic(state, json.dumps({"complete": True}))
    return weights


def _deploy(
    config: ExperimentConfig,
    model: Path,
    name: str,
    seed: int,
    poses: Path | str | None,
    stages: _Stages,
    say: Callable[[str], None],
) -> dict[str, Any]:
    pose_set = "default" if poses is None else Path(str(poses)).stem
    folder = config.out_dir / "deploy" / name / f"seed-{seed}" / pose_set
    report = folder / "report.json"
    label = f"{name} seed {seed}, {pose_set} poses"
    if report.exists():
        say(f"4/5 deploying {label}: done")
        return dict(json.loads(report.read_text()))
    say(f"4/5 deploying {label}: {config.trials} trials per pose")
    for old in folder.glob("deploy-*.mcap") if folder.exists() else []:
        old.unlink()  # trials of an interrupted deployment are rerun whole
    deploy_config = DeployConfig(
        model, folder, trials=config.trials, poses=poses, timeout_s=config.timeout_s, seed=seed, camera_size=224
    )
    return dict(stages.run(f"deploy/{name}/seed-{seed}/{pose_set}", lambda: deploy(deploy_config)))


def _row(shard_path: Path, minutes: float, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One shard's line of results: its data, each seed's outcome, and the totals over the seeds."""
    shard = Shard(shard_path)
    row: dict[str, Any] = {
        "name": shard.name,
        "minutes": minutes,
        "images": shard.manifest["frames"],
        "recorded_s": shard.manifest["recorded_seconds"],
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


def experiment(config: ExperimentConfig, say: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Runs (or resumes) the study; returns one row per shard (images, each seed's success, the totals)."""
    config.out_dir.mkdir(parents=True, exist_ok=True)
    stages = _Stages(config.out_dir)
    session = _record(config, stages, say)
    shards = _slice(config, session, stages, say)
    rows, dagger_rows = [], []
    for shard_path, minutes in zip(shards, config.minutes, strict=True):
        runs = []
        for seed in config.train_seeds():
            model = _train(config, shard_path, seed, stages, say)
            outcome: dict[str, Any] = {"seed": seed, "policy": str(model)}
            for key, poses in (("default", config.poses), ("holdout", config.holdout_poses)):
                if key == "holdout" and (poses is None or minutes not in config.holdout_minutes):
                    continue
                report = _deploy(config, model, shard_path.name, seed, poses, stages, say)
                outcome[key] = report["overall"]
            runs.append(outcome)
            if config.dagger and (not config.dagger_minutes or minutes in config.dagger_minutes):
                from ._dagger import run_dagger

                def evaluate(m: Path, name: str, poses: Path | str | None, seed: int = seed) -> dict[str, Any]:
                    return _deploy(config, m, name, seed, poses, stages, say)

                dagger_rows += run_dagger(config, shard_path, minutes, seed, model, stages, say, evaluate)
        rows.append(_row(shard_path, minutes, runs))
    say("5/5 writing results.md, results.json, success_vs_minutes.png")
    write_results(config, rows, stages.times, dagger_rows)
    return rows
