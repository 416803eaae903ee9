"""A study's training tasks: one run per shard and training seed, or, with `Preset.members` > 1, that many runs
per seed joined into one ensemble policy (`demotape.trainer.make_ensemble`).

Member 0 of seed s is the run a single-run study trains (runs/SHARD/seed-s, seed s), so an ensemble study
reuses a single-run study's runs; member k > 0 trains in runs/SHARD/seed-s-member-k with the seed
s + `MEMBER_SEED_STEP` * k, and the ensemble is runs/SHARD/seed-s/ensemble.pt.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from demotape._io import write_text_atomic
from demotape.dataset import Shard
from demotape.trainer import checkpoint, make_ensemble, train
from demotape.trainer.config import COMPLETE, LAST

from .config import ExperimentConfig
from .errors import LabError
from .executor.jobs import Job, Need
from .presets import MEMBER_SEED_STEP

ENSEMBLE = "ensemble.pt"


def run_dir(config: ExperimentConfig, shard: str, seed: int, member: int = 0) -> Path:
    """Where member `member` of training seed `seed` trains."""
    return config.out_dir / "runs" / shard / (f"seed-{seed}" if member == 0 else f"seed-{seed}-member-{member}")


def weights(config: ExperimentConfig, shard: str, seed: int) -> Path:
    """The policy a training seed deploys: its run's checkpoint (Preset.checkpoint), or its ensemble."""
    if config.settings().members > 1:
        return run_dir(config, shard, seed) / ENSEMBLE
    return config.settings().weights(run_dir(config, shard, seed))


def trained(config: ExperimentConfig, shard: str, seed: int) -> bool:
    """Whether every member of a training seed finished training (its policy can be made)."""
    return all(_complete(run_dir(config, shard, seed, k)) for k in range(config.settings().members))


def _complete(run: Path) -> bool:
    """Whether a run's completion marker says it finished."""
    state = run / COMPLETE
    return state.exists() and bool(json.loads(state.read_text()).get("complete"))


def plan_training(
    config: ExperimentConfig, shard: Path, seed: int, tasks: list[Job], say: Callable[[str], None]
) -> Path | Need:
    """The training seed's policy if it is done, else the tasks that make it added to `tasks` (each member's
    training, then the join) and the Need of the last."""
    members = config.settings().members
    made = [_plan_member(config, shard, seed, k, tasks, say) for k in range(members)]
    if members == 1:
        return made[0]
    out = weights(config, shard.name, seed)
    label = f"{shard.name} seed {seed}"
    if out.exists() and all(isinstance(m, Path) for m in made):
        say(f"3/5 joining {label}'s {members} members: done")
        return out
    _refuse_stale_members(shard, [m for m in made if isinstance(m, Path)])
    key = f"ensemble/{shard.name}/seed-{seed}"
    note = f"3/5 joining {label}'s {members} members into one policy (their mean twist)"
    tasks.append(Job(key, _join_task, (config, shard.name, seed, *made), note=note))
    return Need(key)


def _refuse_stale_members(shard: Path, done: list[Path]) -> None:
    """Refuses, before anything trains, finished members that the join would refuse: trained on another
    version of the shard (a shard re-sliced over other rows, or before checkpoints kept content_sha256). A
    shard the study has still to slice has nothing to compare with: its join checks."""
    if not done or not (shard / "manifest.json").exists():
        return
    now = checkpoint.shard_record(Shard(shard))
    for path in done:
        mine, theirs = checkpoint.shard_key(checkpoint.load(path).get("shard"), now)
        if mine != theirs:
            raise LabError(
                f"{path.parent} was trained on another version of shard {shard.name} ({str(mine)[:12]} vs "
                f"the shard's {str(theirs)[:12]}), so it cannot join the ensemble: move it away to train it again"
            )


def _plan_member(
    config: ExperimentConfig, shard: Path, seed: int, member: int, tasks: list[Job], say: Callable[[str], None]
) -> Path | Need:
    run = run_dir(config, shard.name, seed, member)
    label = f"{shard.name} seed {seed}" + (f" member {member} (seed {_seed(seed, member)})" if member else "")
    if _complete(run):
        say(f"3/5 training {label}: done")
        return config.settings().weights(run)
    r = config.settings().recipe
    resume = (run / LAST).exists()
    note = f"3/5 training {label}{' (resuming)' if resume else ''}: {r.epochs} epochs at {r.image_size} px"
    key = f"train/{shard.name}/seed-{seed}" + (f"/member-{member}" if member else "")
    threads = config.executor.training_threads()  # its cores too: the threads never outnumber them
    after = tuple(t.key for t in tasks if t.key == "slice")
    args = (config, shard, seed, member)
    task = Job(key, _train_task, args, key, threads, config.executor.train_gpus, threads)
    tasks.append(replace(task, after=after, note=note))
    return Need(key)


def _seed(seed: int, member: int) -> int:
    return seed + MEMBER_SEED_STEP * member


def _train_task(config: ExperimentConfig, shard: Path, seed: int, member: int, *, say: Callable[[str], None]) -> Path:
    run = run_dir(config, shard.name, seed, member)
    resume = (run / LAST).exists()  # here, not when planned: a retried task resumes its first attempt
    train_config = config.settings().train_config(shard, run, seed=_seed(seed, member), resume=resume, force=not resume)
    train(train_config, say=lambda line: say(f"    {line}"))
    write_text_atomic(run / COMPLETE, json.dumps({"complete": True}))
    return config.settings().weights(run)


def _join_task(config: ExperimentConfig, shard: str, seed: int, *members: Path, say: Callable[[str], None]) -> Path:
    return make_ensemble(members, weights(config, shard, seed), force=True)
