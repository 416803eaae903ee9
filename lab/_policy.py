"""The policy as the lab deploys it: an image-to-twist function (`robot.PolicyFn`) that also says where it came
from (`meta`: the checkpoint's shard and epoch), as the trainer's `Policy` does; a chunk policy (its `family`
"chunk") runs through the trainer's `ChunkRunner`, chosen here alone (`trial_policy`)."""

from __future__ import annotations

from typing import Any, Protocol

from demotape.robot import ObservationPolicy, PolicyFn, Task, TaskError, load_task, task_from_dict

from .config import DeployConfig
from .errors import LabError


class DeployedPolicy(PolicyFn, Protocol):
    """A `PolicyFn` with the checkpoint's metadata (`shard`, `epoch`, ...)."""

    meta: dict[str, Any]


def is_chunk(policy: DeployedPolicy) -> bool:
    """Whether `policy` is a chunk policy (`trainer.ChunkPolicy`: K actions per tick, read from a whole
    observation); any other callable is image -> twist."""
    return getattr(policy, "family", "regressor") == "chunk"


def check_family(config: DeployConfig, policy: DeployedPolicy) -> None:
    """Refuses chunk execution settings for a policy that gives one action per tick.

    Raises:
        LabError: `config` sets chunk_execution, open_loop_steps or ensemble_m and `policy` is no chunk policy.
    """
    if config.chunk_given and not is_chunk(policy):
        raise LabError(
            f"{config.policy} is a regressor (one action per tick): --chunk-execution, --open-loop-steps and "
            "--ensemble-m are a chunk policy's; leave them out"
        )


def resolved(config: DeployConfig, policy: DeployedPolicy) -> DeployConfig:
    """`config` with a chunk policy's execution filled in (its defaults written out, so the report and every
    session say how the chunks ran); unchanged for a regressor."""
    if not is_chunk(policy):
        return config
    from dataclasses import replace

    settings = config.chunk_settings()
    if settings["execution"] == "open-loop":
        return replace(config, chunk_execution="open-loop", open_loop_steps=settings["steps"])
    return replace(config, chunk_execution="ensemble", ensemble_m=settings["m"])


def trial_policy(config: DeployConfig, policy: DeployedPolicy) -> PolicyFn | ObservationPolicy:
    """What one trial's `PolicySource` runs: the policy itself (image -> twist), or for a chunk policy a fresh
    `ChunkRunner` with the execution `config` chooses (`DeployConfig.chunk_settings`)."""
    if not is_chunk(policy):
        return policy
    from demotape.trainer import ChunkRunner, OpenLoop, TemporalEnsemble

    settings = config.chunk_settings()
    if settings["execution"] == "open-loop":
        return ChunkRunner(policy, OpenLoop(settings["steps"]))
    return ChunkRunner(policy, TemporalEnsemble(settings["m"]))


def policy_info(config: DeployConfig, policy: DeployedPolicy) -> dict[str, Any]:
    """The `policy` entry of a deploy session's metadata; a chunk policy's also says its family, its chunk, the
    cameras it reads and how its chunks ran (a regressor's reads as before chunk policies)."""
    info = {
        "path": str(config.policy),
        "shard": policy.meta.get("shard"),
        "epoch": policy.meta.get("epoch"),
        "runtime": getattr(policy, "runtime", config.runtime),  # any callable with .meta may drive a trial
        "task": trained_task(policy.meta).identity(),
    }
    if is_chunk(policy):
        chunk = {"chunk": getattr(policy, "chunk", None), "cameras": list(getattr(policy, "cameras", ()))}
        info.update(family="chunk", **chunk, **config.chunk_settings())
    return info


def trained_task(meta: dict[str, Any]) -> Task:
    """The task a checkpoint was trained on (its metadata's copy of the spec); the cup task for checkpoints
    from before tasks were data."""
    stored = meta.get("task")
    if isinstance(stored, dict) and isinstance(stored.get("spec"), dict):
        try:
            return task_from_dict(stored["spec"])
        except TaskError as err:
            raise LabError(f"the checkpoint's task spec does not load here: {err}") from err
    return load_task()


def given_task(config: DeployConfig) -> Task:
    """The task `config.task` names (not None), or a LabError with the lines that say what is wrong with it."""
    try:
        return load_task(str(config.task))
    except TaskError as err:
        raise LabError(str(err)) from err


def deploy_task(config: DeployConfig, policy: DeployedPolicy) -> Task:
    """The task a deployment runs: `config.task` where given, else the one the policy was trained on.

    Raises:
        LabError: the task does not load, or differs from the policy's and `config.force_task` is off.
    """
    trained = trained_task(policy.meta)
    if config.task is None:
        return trained
    task = given_task(config)
    if task.digest() != trained.digest() and not config.force_task:
        if task.name != trained.name:
            why = f"the policy was trained on task {trained.name!r}, not {task.name!r}"
        else:
            why = (
                f"task {task.name!r} here differs from the spec the policy was trained on "
                f"(digest {task.digest()} vs {trained.digest()})"
            )
        raise LabError(
            f"{why}: its goal and scene are another task's, so its trials would not measure it; "
            "pass --force-task to run it anyway"
        )
    return task
