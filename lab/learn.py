"""The learner: a policy per checkpoint of demo time, each continuing the last, with an estimate and the advice.

`Learner.checkpoint` trains the policy of one nested shard (the first M demo minutes, sliced as `slice` slices
them) from the previous checkpoint's weights (`TrainConfig.init_from`; the first from scratch), estimates it
(the validation loss on the shard's held-back demos and, in the sim, closed-loop trials from the task's pose
set) and asks the advisor (`advice.py`). Every checkpoint is a normal run directory (runs/TASK-M: checkpoints,
loss curve, metrics; its checkpoint's shard entry names the shard, whose manifest names the sessions and demo
minutes it saw), usable by `deploy`, `replay` and `export`; learn.json holds the curve and the advice.

Two drivers: `advise_sessions` runs it over finished recordings (`demotape advise`), and `LiveLearner`
(live_learn.py) runs it in its own process beside a recording (`record --learn`, `teleop --learn`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic

from .advice import Advice, Estimate, advise, enough_at
from .config import DeployConfig, LearnConfig
from .errors import LabError
from .stats import wilson

LEARN_JSON = "learn.json"
FORMAT_VERSION = 1


def session_facts(path: Path) -> tuple[str, float]:
    """A finished session's task name and its demo clock's length [s] (its first to its last message)."""
    from mcap.reader import make_reader

    from demotape.dataset.task import session_task
    from demotape.recorder.topics import SESSION_METADATA

    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            meta = next((dict(m.metadata) for m in reader.iter_metadata() if m.name == SESSION_METADATA), {})
    except Exception as err:  # mcap raises several types for a truncated or foreign file
        why = f"not a readable, finished MCAP session ({err}); `demotape recover` a .part first"
        raise LabError(f"{path}: {why}") from None
    if summary is None or summary.statistics is None:
        raise LabError(f"{path}: has no summary (unfinished?); `demotape recover` it first")
    stats = summary.statistics
    return session_task(meta, str(path)).name, (stats.message_end_time - stats.message_start_time) / 1e9


class Learner:
    """Trains, estimates and advises checkpoint by checkpoint; writes out_dir/learn.json after each.

    Args:
        config: the learner's settings.
        task: the task's name (the shards are TASK-M).
        sessions: the recordings it learns from (for learn.json).
        say: receives one line per checkpoint.
        on_checkpoint: receives each checkpoint's entry as it is kept (a live view's learning panel).
    """

    def __init__(
        self,
        config: LearnConfig,
        task: str,
        sessions: list[Path],
        say: Callable[[str], None] = print,
        on_checkpoint: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.config = config
        self.on_checkpoint = on_checkpoint
        self.progress: Callable[[str, int, int], None] | None = None  # called in training and estimates
        self.task = task
        self.sessions = [str(p) for p in sessions]
        self.say = say
        self.preset = config.settings()
        self.checkpoints: list[dict[str, Any]] = []
        self.previous: Path | None = None
        self.ready: dict[str, Any] | None = None
        path = config.out_dir / LEARN_JSON
        if path.exists() and not config.force:
            raise LabError(f"{path} exists: a learner ran here; pass --force to start over")

    @property
    def shards(self) -> Path:
        return self.config.out_dir / "shards"

    def shard_name(self, minutes: float) -> str:
        return f"{self.task}-{minutes:g}"

    def slice(self, sessions: list[Path], minutes: list[float]) -> list[Path]:
        """Slices the checkpoints' nested shards from `sessions`, as `slice --minutes ...` would."""
        from demotape.dataset import DatasetError, SliceConfig, slice_sessions

        sliced = SliceConfig(
            tuple(sessions),
            self.shards,
            tuple(minutes),
            name=self.task,
            fps=self.preset.fps,
            seed=self.config.seed,
            force=True,
        )
        try:
            slice_sessions(sliced, warn=lambda line: self.say(f"    warning: {line}"))
        except DatasetError as err:
            raise LabError(str(err)) from err
        return [self.shards / self.shard_name(m) for m in minutes]

    def checkpoint(self, shard: Path, minutes: float, epochs: int | None = None) -> dict[str, Any]:
        """Trains, estimates and advises on `shard` (the first `minutes` demo minutes); returns the entry."""
        return self.conclude(self.train(shard, minutes, epochs))

    def train(self, shard: Path, minutes: float, epochs: int | None = None) -> dict[str, Any]:
        """Trains the checkpoint of `shard` from the previous one's weights; returns its entry (not yet kept)."""
        from demotape.dataset import Shard
        from demotape.trainer import TrainerError, train

        config = self.config
        epochs = epochs or config.epochs
        run = config.out_dir / "runs" / shard.name
        frames = Shard(shard).meta.frames
        start = time.perf_counter()
        train_config = self.preset.train_config(
            shard, run, seed=config.seed, epochs=epochs, init_from=self.previous, force=True
        )
        try:
            result = train(train_config, progress=self.progress, say=lambda line: None)
        except TrainerError as err:
            raise LabError(str(err)) from err
        weights = self.preset.weights(run)
        val_loss = result.metrics[-1].get("val_loss") if self.preset.checkpoint == "last" else result.best_val_loss
        entry: dict[str, Any] = {
            "minutes": minutes,
            "shard": str(shard),
            "run": str(run),
            "policy": str(weights),
            "frames": frames,
            "epochs": epochs,
            "from": None if self.previous is None else str(self.previous),
            "train_s": round(time.perf_counter() - start, 2),
            "val_loss": None if val_loss is None or not math.isfinite(val_loss) else float(val_loss),
            "trained_at": time.time(),
        }
        self.previous = weights
        return entry

    def conclude(self, entry: dict[str, Any]) -> dict[str, Any]:
        """Estimates a trained checkpoint (closed loop, where `estimate`), asks the advisor, keeps the entry,
        writes learn.json and says its line."""
        if self.config.estimate:
            entry.update(self._estimate(Path(entry["policy"]), Path(entry["shard"]).name))
        advice = advise([*self.curve(), _estimate_of(entry)], self.config.rule())
        entry.update(advice=advice.word, reason=advice.reason)
        self.checkpoints.append(entry)
        self.write()
        self.say(self.line(entry))
        if self.on_checkpoint is not None:
            self.on_checkpoint(entry)
        return entry

    def _estimate(self, weights: Path, name: str) -> dict[str, Any]:
        from .deploy import deploy

        start = time.perf_counter()
        out = self.config.out_dir / "estimates" / name
        deploy_config = DeployConfig(
            weights,
            out,
            trials=self.config.trials,
            poses=self.config.poses,
            seed=self.config.seed,
            timeout_s=self.config.timeout_s,
            camera_size=224,
            force=True,
            workers=self.config.workers,
        )
        report = deploy(deploy_config, progress=self.progress)
        k, n = int(report["overall"]["successes"]), int(report["overall"]["trials"])
        lo, hi = wilson(k, n)
        return {
            "successes": k,
            "trials": n,
            "interval_95": [round(lo, 4), round(hi, 4)],
            "estimate_s": round(time.perf_counter() - start, 2),
            "report": str(out / "report.json"),
        }

    def curve(self) -> list[Estimate]:
        return [_estimate_of(e) for e in self.checkpoints]

    def advice(self) -> Advice | None:
        return advise(self.curve(), self.config.rule()) if self.checkpoints else None

    def line(self, e: dict[str, Any]) -> str:
        """A checkpoint's line: its data, loss and timing, then the advisor's reason (with the success)."""
        loss = "-" if e["val_loss"] is None else f"{e['val_loss']:.3f}"
        timing = f"trained {e['train_s']:.0f} s ({e['epochs']} epoch{'s' if e['epochs'] != 1 else ''})"
        if "estimate_s" in e:
            timing += f", estimated {e['estimate_s']:.0f} s"
        name = self.shard_name(e["minutes"])
        return f"learn: {name}: {e['frames']} frames, val loss {loss}; {timing} | {e['reason']}"

    def report(self) -> dict[str, Any]:
        """learn.json's content."""
        advice = self.advice()
        return {
            "format_version": FORMAT_VERSION,
            "kind": "demotape.learn",
            "task": self.task,
            "sessions": self.sessions,
            "config": self.config.to_dict(),
            "rule": self.config.rule().to_dict(),
            "checkpoints": self.checkpoints,
            "advice": None if advice is None else {"word": advice.word, "reason": advice.reason},
            "enough_at_minutes": enough_at(self.curve(), self.config.rule()),
            "policy": self.checkpoints[-1]["policy"] if self.checkpoints else None,
            "ready": self.ready,
        }

    def write(self) -> None:
        self.config.out_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.config.out_dir / LEARN_JSON, json.dumps(self.report(), indent=2) + "\n")


def _estimate_of(entry: dict[str, Any]) -> Estimate:
    return Estimate(entry["minutes"], entry["val_loss"], entry.get("successes"), entry.get("trials", 0))


def advise_sessions(sessions: list[Path], config: LearnConfig, say: Callable[[str], None] = print) -> dict[str, Any]:
    """The learner over finished recordings (`demotape advise`): a checkpoint every `config.every_minutes` of
    their demo time, each trained, estimated and advised in turn; returns learn.json's content.

    Raises:
        LabError: an unreadable or unfinished session, sessions of different tasks, an earlier learner's
            directory without `force`.
    """
    if not sessions:
        raise LabError("advise: give at least one session file")
    facts = [session_facts(Path(p)) for p in sessions]
    tasks = sorted({name for name, _ in facts})
    if len(tasks) > 1:
        raise LabError(f"advise: the sessions teach different tasks ({', '.join(tasks)}); give one task's")
    learner = Learner(config, tasks[0], [Path(p) for p in sessions], say)
    total = sum(seconds for _, seconds in facts) / 60.0
    minutes = config.checkpoints(total)
    at = ", ".join(f"{m:g}" for m in minutes)
    say(f"advise: {total:.1f} demo minutes in {len(sessions)} session(s): checkpoints at {at}")
    for m, shard in zip(minutes, learner.slice([Path(p) for p in sessions], minutes), strict=True):
        learner.checkpoint(shard, m)
    return learner.report()
