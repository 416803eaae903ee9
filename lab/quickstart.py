"""`demotape quickstart`: the whole pipeline on the embedded sim default, small enough for a laptop CPU.

record -> slice (one shard) -> train (a short CPU run) -> deploy (3 trials) -> replay -> view; prints each
artifact and how to open it.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from demotape.dataset import SliceConfig, slice_sessions
from demotape.player import ReplayConfig, replay, view
from demotape.recorder import RecordConfig, record_session
from demotape.robot import Task, TaskError, TeacherConfig, load_task
from demotape.trainer import train
from demotape.trainer.config import LAST

from .config import DeployConfig, QuickstartConfig
from .deploy import deploy
from .errors import LabError
from .presets import task_preset

QUICKSTART_POSES = ("close-1", "close-3", "far-1")


class Artifact(NamedTuple):
    """One output of the quickstart and how to look at it."""

    what: str
    path: Path
    open_with: str


def quickstart(config: QuickstartConfig, say: Callable[[str], None] = print) -> list[Artifact]:
    """Runs the pipeline end to end; returns the artifacts in the order they were made.

    Raises:
        LabError: out_dir holds an earlier quickstart (without force), or a stage fails.
    """
    out = config.out_dir
    if out.exists() and any(out.iterdir()):
        if not config.force:
            raise LabError(f"{out} is not empty; pass --force to replace the quickstart there")
        shutil.rmtree(out)
    try:
        task = load_task(config.task)
        recipe = task_preset("fast", task)  # the fast preset as the task is taught (its [recipe])
    except TaskError as err:
        raise LabError(str(err)) from err
    say(f"1/6 recording {config.minutes:g} minutes of scripted-teacher demonstrations")
    teacher = TeacherConfig(perturb=recipe.perturb)
    rec = record_session(
        RecordConfig(
            out_dir=out / "recordings", minutes=config.minutes, seed=config.seed, teacher=teacher, task=config.task
        )
    )
    say(f"2/6 slicing {rec.recorded_s:.0f} s of demonstrations into one shard")
    (shard,) = slice_sessions(
        SliceConfig((rec.path,), out / "shards", (config.minutes,), fps=recipe.fps, seed=config.seed),
        warn=lambda line: say(f"    warning: {line}"),
    )
    say(f"3/6 training {config.epochs} epochs at {config.image_size} px on {shard.train_images} images")
    if recipe.members > 1:  # a quickstart is one run; a study makes the task's ensembles (experiment)
        say(f"    task {task.name} is taught with {recipe.members} runs per policy (recipe.members): this trains one")
    run = train(
        recipe.train_config(
            shard.path, out / "run", epochs=config.epochs, image_size=config.image_size, seed=config.seed
        ),
        say=lambda line: say(f"    {line}"),
    )
    model = run.run_dir / LAST  # the final epoch, as the study deploys
    _deploy_a_few(config, task, model, say)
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


def _deploy_a_few(config: QuickstartConfig, task: Task, model: Path, say: Callable[[str], None]) -> None:
    """Step 4: the policy deployed once from each of a few of the task's default poses (poses.json)."""
    poses = config.out_dir / "poses.json"
    task_poses = task.pose_set("default")
    chosen = [p for p in task_poses if p.name in QUICKSTART_POSES] or task_poses[: len(QUICKSTART_POSES)]
    poses.write_text(json.dumps([p.to_dict() for p in chosen], indent=2))
    say(f"4/6 deploying: {len(chosen)} closed-loop trials")
    report = deploy(
        DeployConfig(
            model,
            config.out_dir / "deploy",
            trials=1,
            poses=poses,
            timeout_s=config.timeout_s,
            seed=config.seed,
            task=config.task,
        )
    )
    overall = report["overall"]
    say(f"    {overall['successes']}/{overall['trials']} reached the goal; loop {overall['loop_hz_median']:.0f} Hz")
