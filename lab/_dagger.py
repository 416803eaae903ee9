"""`experiment --dagger N`: HG-DAgger rounds after each shard's first training, with the scripted teacher
taking over (robot/takeover.py) as the person would.

Each round of a shard and training seed:
1. collect: the current policy is deployed with the teacher ready to take over, from start poses drawn as the
   teacher draws its demonstrations' (the training distribution: cup anywhere on its area, never the
   evaluation poses); the teacher's corrections are recorded as demonstrations;
2. aggregate: a new shard = the previous one + the round's corrections (`slice --extend`);
3. retrain on it from scratch with the same recipe and seed;
4. evaluate from the study's pose set, as the plain behaviour-cloning policies are.
Human time = the shard's demo minutes + every correction second so far: the x axis of the BC curve.
Every step leaves files and is skipped on a rerun once they are complete.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic
from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.robot import load_task
from demotape.robot.teacher import sample_demo_starts
from demotape.trainer import train
from demotape.trainer.config import COMPLETE, LAST

from ._stages import Stages
from .config import DeployConfig, ExperimentConfig
from .deploy import deploy


def _collect(config: ExperimentConfig, model: Path, folder: Path, seed: int, name: str, r: int) -> dict[str, Any]:
    for old in folder.glob("deploy-*.mcap") if folder.exists() else []:
        old.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    poses = sample_demo_starts(
        config.dagger_trials, seed=zlib.crc32(f"{config.seed}/{seed}/{name}/{r}".encode()), task=load_task(config.task)
    )
    write_text_atomic(folder / "poses.json", json.dumps([p.to_dict() for p in poses], indent=2) + "\n")
    collect = DeployConfig(
        model,
        folder,
        trials=1,
        poses=folder / "poses.json",
        timeout_s=config.timeout_s,
        seed=seed,
        camera_size=224,
        takeover="teacher",
        force=True,
        task=config.task,
    )
    return deploy(collect)


def _aggregate(config: ExperimentConfig, base: Path, collected: Path, target: Path) -> Path:
    sessions = tuple(sorted(collected.glob("deploy-*.mcap")))
    extend = SliceConfig(
        sessions,
        target.parent,
        name=target.name,
        fps=config.settings().fps,
        seed=config.seed,
        val_fraction=0.0,  # every correction trains; the base shard keeps its own validation demos
        extend=base,
        force=True,
    )
    slice_sessions(extend, warn=lambda line: None)
    return target


def run_dagger(
    config: ExperimentConfig,
    shard: Path,
    minutes: float,
    seed: int,
    model: Path,
    stages: Stages,
    say: Callable[[str], None],
    evaluate: Callable[[Path, str, Path | str | None], dict[str, Any]],
) -> list[dict[str, Any]]:
    """The DAgger rounds of one shard and seed; one result row per round (human minutes, success)."""
    rows = []
    current_shard, current_model = shard, model
    for r in range(1, config.dagger + 1):
        row = _round(config, shard, minutes, seed, r, current_shard, current_model, stages, say)
        current_shard, current_model = Path(row.pop("shard_path")), Path(row["policy"])
        row["default"] = evaluate(current_model, f"{shard.name}-dagger{r}", config.poses)["overall"]
        if r == config.dagger and config.holdout_poses is not None:
            row["holdout"] = evaluate(current_model, f"{shard.name}-dagger{r}", config.holdout_poses)["overall"]
        rows.append(row)
    return rows


def _round(
    config: ExperimentConfig,
    shard: Path,
    minutes: float,
    seed: int,
    r: int,
    base: Path,
    model: Path,
    stages: Stages,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """Collect, aggregate and retrain once; the round's row (without its evaluation)."""
    s = config.settings()
    folder = config.out_dir / "dagger" / shard.name / f"seed-{seed}" / f"round-{r}"
    label = f"{shard.name} seed {seed} DAgger round {r}/{config.dagger}"
    key = f"{shard.name}/seed-{seed}/round-{r}"
    report = folder / "collect" / "report.json"
    if report.exists():
        say(f"    {label}: collection done")
        collected = dict(json.loads(report.read_text()))
    else:
        say(f"    {label}: collecting {config.dagger_trials} trials with the teacher ready to take over")
        collected = stages.run(
            f"dagger-collect/{key}", lambda: _collect(config, model, folder / "collect", seed, shard.name, r)
        )
    row = {"shard": shard.name, "minutes": minutes, "seed": seed, "round": r, "collect": collected["overall"]}
    if not collected["overall"]["takeovers"]:
        say(f"    {label}: the teacher never took over; nothing to aggregate, the policy stays")
        return {**row, **_data(base), "policy": str(model)}
    target = folder / f"{shard.name}-dagger{r}"
    if not (target / "manifest.json").exists():
        stages.run(f"dagger-slice/{key}", lambda: _aggregate(config, base, folder / "collect", target))
    run = folder / "run"
    state = run / COMPLETE
    if state.exists() and json.loads(state.read_text()).get("complete"):
        say(f"    {label}: retraining done")
    else:
        say(f"    {label}: retraining on the aggregate ({s.recipe.epochs} epochs)")
        resume = (run / LAST).exists()
        tc = s.train_config(
            target, run, seed=seed, resume=resume, force=not resume, correction_weight=config.correction_weight
        )
        stages.run(f"dagger-train/{key}", lambda: train(tc, say=lambda line: None))
        write_text_atomic(state, json.dumps({"complete": True}))
    return {**row, **_data(target), "policy": str(s.weights(run))}


def _data(shard: Path) -> dict[str, Any]:
    """A round's training set: its path, images and human minutes (the demo minutes plus the corrections)."""
    meta = Shard(shard).meta
    corrections = (meta.corrections or {}).get("recorded_seconds", 0.0)
    return {
        "shard_path": str(shard),
        "human_minutes": float(meta.demo_minutes),
        "correction_s": corrections,
        "images": meta.frames,
    }
