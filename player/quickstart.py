"""`demotape quickstart`: the whole pipeline on the embedded sim default, small enough for a laptop CPU.

record -> slice (one shard) -> train (a short CPU run) -> deploy (3 trials) -> replay -> view; prints each
artifact and how to open it.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from demotape.dataset import SliceConfig, slice_sessions
from demotape.recorder import RecordConfig, record_session
from demotape.robot import TeacherConfig
from demotape.trainer import train

from .deploy import DeployConfig, deploy
from .errors import PlayerError
from .experiment import PRESETS
from .poses import DEFAULT_POSES
from .replay import ReplayConfig, replay
from .view import view

QUICKSTART_POSES = ("close-1", "close-3", "far-1")


@dataclass(frozen=True)
class QuickstartConfig:
    """Settings of `demotape quickstart` (the defaults take about 3 minutes on a 2-core CPU).

    The recipe is the fast study preset's (DART demos, 96 px through a half-width ResNet-18 with layer4
    dilated, bf16, quarter-turn augmentation) on 6 minutes of demonstrations: 3 start poses then reach the
    goal where the same recipe on 3 minutes and a plain 96 px ResNet-18 did not.

    Attributes:
        out_dir: where everything goes.
        minutes: demonstration minutes to record (all of them make the one shard).
        image_size: training and policy input size [px].
        epochs: training epochs.
        timeout_s: session seconds per deployment trial.
        seed: seeds the teacher, the split and training.
        force: replace an earlier quickstart in out_dir.
    """

    out_dir: Path
    minutes: float = 6.0
    image_size: int = 96
    epochs: int = 20
    timeout_s: float = 30.0
    seed: int = 0
    force: bool = False


class Artifact(NamedTuple):
    """One output of the quickstart and how to look at it."""

    what: str
    path: Path
    open_with: str


def quickstart(config: QuickstartConfig, say: Callable[[str], None] = print) -> list[Artifact]:
    """Runs the pipeline end to end; returns the artifacts in the order they were made.

    Raises:
        PlayerError: out_dir holds an earlier quickstart (without force), or a stage fails.
    """
    out = config.out_dir
    if out.exists() and any(out.iterdir()):
        if not config.force:
            raise PlayerError(f"{out} is not empty; pass --force to replace the quickstart there")
        shutil.rmtree(out)
    recipe = PRESETS["fast"]
    say(f"1/6 recording {config.minutes:g} minutes of scripted-teacher demonstrations")
    teacher = TeacherConfig(perturb=recipe.perturb)
    rec = record_session(
        RecordConfig(out_dir=out / "recordings", minutes=config.minutes, seed=config.seed, teacher=teacher)
    )
    say(f"2/6 slicing {rec.recorded_s:.0f} s of demonstrations into one shard")
    (shard,) = slice_sessions(
        SliceConfig((rec.path,), out / "shards", (config.minutes,), fps=recipe.fps, seed=config.seed),
        warn=lambda line: say(f"    warning: {line}"),
    )
    say(f"3/6 training {config.epochs} epochs at {config.image_size} px on {shard.train_images} images")
    run = train(
        recipe.train_config(
            shard.path, out / "run", epochs=config.epochs, image_size=config.image_size, seed=config.seed
        ),
        say=lambda line: say(f"    {line}"),
    )
    model = run.run_dir / "last.pt"  # the final epoch, as the study deploys
    poses = out / "poses.json"
    poses.write_text(json.dumps([p for p in DEFAULT_POSES if p["name"] in QUICKSTART_POSES], indent=2))
    say(f"4/6 deploying: {len(QUICKSTART_POSES)} closed-loop trials")
    report = deploy(
        DeployConfig(model, out / "deploy", trials=1, poses=poses, timeout_s=config.timeout_s, seed=config.seed)
    )
    overall = report["overall"]
    say(f"    {overall['successes']}/{overall['trials']} reached the goal; loop {overall['loop_hz_median']:.0f} Hz")
    say("5/6 replaying the policy against the teacher")
    rep = replay(ReplayConfig((rec.path,), model, out / "replay"))
    say("6/6 logging the session with the policy to Rerun")
    rrd = view(rec.path, policy_path=model, save=out / "session.rrd")
    assert rrd is not None
    return [
        Artifact("teleop session (MCAP)", rec.path, f"rerun {rec.path}  |  demotape info {rec.path}"),
        Artifact("training shard", shard.path, f"demotape dataset info {shard.path}"),
        Artifact("policy", model, f"loss curve: {run.run_dir / 'loss_curve.png'}"),
        Artifact("deployment report", out / "deploy" / "report.json", "each trial: rerun DEPLOY.mcap"),
        Artifact("replay report", rep.report_path, f"rerun {rep.rrd_path}"),
        Artifact("session + policy view", rrd, f"rerun {rrd}"),
    ]
