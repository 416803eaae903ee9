"""`demotape experiment`: the paper's whole study in the sim, one command, resumable.

1. record 20 minutes (session clock) of scripted-teacher demonstrations;
2. slice cup-4 ... cup-20;
3. train one policy per shard;
4. deploy each with 9 poses x 2 trials;
5. write results.md (the Table I analog and the success rate per shard beside the paper's), results.json
   and success_vs_minutes.png.
A rerun skips every stage whose outputs are complete (a training run interrupted mid-way resumes).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic
from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.recorder import RecordConfig, record_session
from demotape.robot import TeacherConfig
from demotape.trainer import TrainConfig, train

from .deploy import DeployConfig, deploy
from .errors import PlayerError

# Table I of Cosgun et al.; the paper's text gives success only as "lowest at 4 minutes, rising, 100% at 16 and 20".
PAPER_IMAGES = {4: 672, 8: 1306, 12: 1997, 16: 2686, 20: 3399}
PAPER_SUCCESS = {16: 1.0, 20: 1.0}


@dataclass(frozen=True)
class Preset:
    """Settings of a study preset.

    Attributes:
        image_size: policy input [px].
        epochs: training epochs per shard.
        batch_size: training batch size.
        fps: slice rate per second of recorded time; 16.6 makes the default teacher's 20 minutes (about
            205 s of button-on time) about the paper's 3399 images.
        lr: learning rate.
        perturb: the teacher's DART push during demos (fraction of full stick; 0 = off).
        checkpoint: which weights each shard deploys: "last" (the final epoch) or "best" (lowest validation
            loss). With a few held-out demos the validation minimum is noisy and often an early, undertrained
            epoch; the final one gives every shard the same training (neither won clearly in closed loop).
    """

    image_size: int
    epochs: int
    batch_size: int = 32
    fps: float = 16.6
    lr: float = 1e-3
    perturb: float = 0.0
    checkpoint: str = "last"

    def __post_init__(self) -> None:
        if self.checkpoint not in ("last", "best"):
            raise PlayerError(f"Preset.checkpoint must be 'last' or 'best', got {self.checkpoint!r}")


PRESETS = {
    # Fits the study in about an hour on a 2-core CPU. DART demos are longer (the teacher corrects the push), so
    # 20 minutes hold about 219 s of button-on time and 15.5 images per second keep Table I's counts.
    "fast": Preset(image_size=64, epochs=15, fps=15.5, perturb=0.3),
    "paper": Preset(image_size=224, epochs=30),  # as the paper: 224 px, ResNet-18; meant for a GPU
}


@dataclass(frozen=True)
class ExperimentConfig:
    """Settings of `demotape experiment`.

    Attributes:
        out_dir: the study directory (recordings/, shards/, runs/, deploy/, results.*).
        preset: "fast" or "paper".
        minutes: the shards' demo minutes.
        poses: deployment start poses (None: the default 9).
        trials: trials per pose.
        timeout_s: session seconds per trial.
        seed: seeds the teacher, the split, training and trial noise.
    """

    out_dir: Path
    preset: str = "fast"
    minutes: tuple[float, ...] = (4.0, 8.0, 12.0, 16.0, 20.0)
    poses: Path | None = None
    trials: int = 2
    timeout_s: float = 60.0
    seed: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise PlayerError(f"unknown preset {self.preset!r}; choose from {', '.join(PRESETS)}")

    def settings(self) -> Preset:
        """The preset with any overrides applied."""
        return Preset(**{**asdict(PRESETS[self.preset]), **self.overrides})


def _record(config: ExperimentConfig, say: Callable[[str], None]) -> Path:
    folder = config.out_dir / "recordings"
    done = sorted(folder.glob("teleop-*.mcap")) if folder.exists() else []
    if done:
        say(f"1/5 recording: done ({done[0].name})")
        return done[0]
    for stale in folder.glob("*.part") if folder.exists() else []:
        stale.unlink()  # a killed recording: start the session over, the study needs it whole
    say(f"1/5 recording {max(config.minutes):g} minutes of demonstrations")
    teacher = TeacherConfig(perturb=config.settings().perturb)
    return record_session(
        RecordConfig(out_dir=folder, minutes=max(config.minutes), seed=config.seed, teacher=teacher)
    ).path


def _slice(config: ExperimentConfig, session: Path, say: Callable[[str], None]) -> list[Path]:
    folder = config.out_dir / "shards"
    names = [SliceConfig((session,), folder, config.minutes).shard_name(m) for m in config.minutes]
    paths = [folder / n for n in names]
    if all((p / "manifest.json").exists() for p in paths):
        say("2/5 slicing: done")
        return paths
    say(f"2/5 slicing {', '.join(names)} at {config.settings().fps:g} images per recorded second")
    slice_sessions(
        SliceConfig((session,), folder, config.minutes, fps=config.settings().fps, seed=config.seed, force=True),
        warn=lambda line: say(f"    warning: {line}"),
    )
    return paths


def _train(config: ExperimentConfig, shard: Path, say: Callable[[str], None]) -> Path:
    run = config.out_dir / "runs" / shard.name
    s = config.settings()
    state = run / "state.json"
    weights = run / ("last.pt" if s.checkpoint == "last" else "model.pt")
    if state.exists() and json.loads(state.read_text()).get("complete"):
        say(f"3/5 training {shard.name}: done")
        return weights
    resume = (run / "last.pt").exists()
    say(f"3/5 training {shard.name}{' (resuming)' if resume else ''}: {s.epochs} epochs at {s.image_size} px")
    train(
        TrainConfig(
            shard,
            run,
            epochs=s.epochs,
            batch_size=s.batch_size,
            lr=s.lr,
            image_size=s.image_size,
            seed=config.seed,
            resume=resume,
            force=not resume,
        ),
        say=lambda line: say(f"    {line}"),
    )
    write_text_atomic(state, json.dumps({"complete": True}))
    return weights


def _deploy(config: ExperimentConfig, model: Path, name: str, say: Callable[[str], None]) -> dict[str, Any]:
    folder = config.out_dir / "deploy" / name
    report = folder / "report.json"
    if report.exists():
        say(f"4/5 deploying {name}: done")
        return dict(json.loads(report.read_text()))
    say(f"4/5 deploying {name}: {config.trials} trials per pose")
    for old in folder.glob("deploy-*.mcap") if folder.exists() else []:
        old.unlink()  # trials of an interrupted deployment are rerun whole
    return deploy(
        DeployConfig(
            model,
            folder,
            trials=config.trials,
            poses=config.poses,
            timeout_s=config.timeout_s,
            seed=config.seed,
            camera_size=224,
        )
    )


def _results(config: ExperimentConfig, rows: list[dict[str, Any]]) -> None:
    s = config.settings()
    out = config.out_dir
    results = {"preset": config.preset, "settings": asdict(s), "rows": rows}
    write_text_atomic(out / "results.json", json.dumps(results, indent=2) + "\n")
    lines = [
        f"# demotape experiment ({config.preset} preset)",
        "",
        f"Scripted teacher in the MuJoCo sim (DART push {s.perturb:g} of full stick); {s.image_size} px, {s.epochs} "
        f"epochs, slices at {s.fps:g} images per second of recorded time; each policy ({s.checkpoint} epoch's "
        f"weights) deployed from 9 start poses x {config.trials} trials.",
        "",
        "| training set | demo time (min) | images | paper images | success | paper success |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        m = int(r["minutes"]) if float(r["minutes"]).is_integer() else r["minutes"]
        paper = PAPER_SUCCESS.get(m)
        lines.append(
            f"| {r['name']} | {m} | {r['images']} | {PAPER_IMAGES.get(m, '-')} | "
            f"{100 * r['success_rate']:.0f}% ({r['successes']}/{r['trials']}) | "
            f"{'-' if paper is None else f'{100 * paper:.0f}%'} |"
        )
    lines += ["", "The paper reports success lowest at 4 minutes, rising with demo time, and 100% at 16 and 20.", ""]
    write_text_atomic(out / "results.md", "\n".join(lines))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.plot([r["minutes"] for r in rows], [100 * r["success_rate"] for r in rows], "o-", label="demotape (sim)")
    ax.plot(list(PAPER_SUCCESS), [100 * v for v in PAPER_SUCCESS.values()], "s", label="paper")
    ax.set(
        xlabel="demonstration time (min)",
        ylabel="success rate (%)",
        ylim=(-5, 105),
        title=f"success vs demo minutes ({config.preset})",
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = out / ".success_vs_minutes.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, out / "success_vs_minutes.png")


def experiment(config: ExperimentConfig, say: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Runs (or resumes) the study; returns one row per shard (images, success rate, time to goal)."""
    config.out_dir.mkdir(parents=True, exist_ok=True)
    session = _record(config, say)
    shards = _slice(config, session, say)
    rows = []
    for shard_path, minutes in zip(shards, config.minutes, strict=True):
        model = _train(config, shard_path, say)
        report = _deploy(config, model, shard_path.name, say)
        shard = Shard(shard_path)
        rows.append(
            {
                "name": shard.name,
                "minutes": minutes,
                "images": shard.manifest["frames"],
                "recorded_s": shard.manifest["recorded_seconds"],
                **report["overall"],
            }
        )
    say("5/5 writing results.md, results.json, success_vs_minutes.png")
    _results(config, rows)
    return rows
