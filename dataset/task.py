"""The task a recording or a shard is of, read from what it stores (docs/tasks.md, docs/dataset.md).

A session carries its task in its `demotape.session` metadata: `task` (the name), `task_spec` (the whole spec,
`Task.to_dict()` as JSON) and `task_digest` (`Task.digest()`). Sessions without `task_spec` are the cup task:
every recording made before tasks were data is, and so are inputs with no demotape metadata at all (bare
ROS 2 files, rosbag2 directories, foreign LeRobot datasets). A shard's manifest records the task of its
sessions as `task` = {name, digest, source, spec}; a manifest without one (shards sliced before) is the cup
task too. The trainer copies the shard's entry into the checkpoint's meta.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

from demotape.robot.task.goal import GoalSpec
from demotape.robot.task.load import DEFAULT_TASK, Task, TaskError, load_task, task_from_dict

from .errors import DatasetError

SPEC_KEY, DIGEST_KEY, NAME_KEY = "task_spec", "task_digest", "task"


@lru_cache(maxsize=1)
def legacy_task() -> Task:
    """The task of a recording or shard that names none: the built-in cup task (read once per process)."""
    return load_task(DEFAULT_TASK)


def _spec(raw: Any, where: str) -> dict[str, Any]:
    """A stored spec as a dict: session metadata holds JSON text, a decoded copy (the player's) a dict."""
    if isinstance(raw, str):
        try:
            raw = json.loads(raw)
        except ValueError as err:
            raise DatasetError(f"{where}: {SPEC_KEY} is not valid JSON: {err}") from None
    if not isinstance(raw, dict):
        raise DatasetError(f"{where}: {SPEC_KEY} must be a task spec (a JSON object), got {type(raw).__name__}")
    return raw


def _from_spec(raw: dict[str, Any], where: str) -> Task:
    try:
        return task_from_dict(raw)
    except TaskError as err:
        # One line (a reader's error is one line): the spec's bad values joined.
        raise DatasetError(f"{where}: its stored task is not usable: {'; '.join(err.lines)}") from err


def session_task(metadata: Mapping[str, Any], where: str = "session") -> Task:
    """The task of a session from its `demotape.session` metadata (raw strings or decoded values).

    Args:
        metadata: the session's metadata ({} for inputs without any: the cup task).
        where: the file, for messages.

    Raises:
        DatasetError: a `task_spec` that does not read as a task, or a session that names a task other than
            the cup without carrying its spec.
    """
    if SPEC_KEY in metadata:
        return _from_spec(_spec(metadata[SPEC_KEY], where), where)
    name = metadata.get(NAME_KEY) or DEFAULT_TASK
    if name != DEFAULT_TASK:
        raise DatasetError(
            f"{where} names task {name!r} but carries no {SPEC_KEY}: only the cup task may be left implicit "
            "(recordings made before tasks were data)"
        )
    return legacy_task()


def session_goal(metadata: Mapping[str, Any], where: str = "session") -> GoalSpec | None:
    """A session's goal test: its task's goal when it carries `task_spec`, else its pre-task cup-only `goal`
    key; None when it has neither (a real arm's session: no goal to test)."""
    if SPEC_KEY in metadata:
        return session_task(metadata, where).goal
    raw = metadata.get("goal")
    if raw is None:
        return None
    try:
        goal = json.loads(raw) if isinstance(raw, str) else raw
        return GoalSpec.from_dict(goal) if isinstance(goal, dict) else None
    except (ValueError, TypeError):
        return None


def task_entry(task: Task) -> dict[str, Any]:
    """What a shard manifest and a checkpoint record of a task: name, digest, source and the whole spec."""
    return {**task.identity(), "spec": task.to_dict()}


def manifest_task(manifest: Mapping[str, Any]) -> dict[str, Any]:
    """A shard manifest's `task` entry; the cup task's for manifests written before shards recorded one."""
    entry = manifest.get("task")
    if entry is None:
        return task_entry(legacy_task())
    if not (isinstance(entry, dict) and isinstance(entry.get("spec"), dict) and isinstance(entry.get("name"), str)):
        raise DatasetError("the manifest's task must hold name, digest, source and spec: tampered?")
    return dict(entry)


def entry_task(entry: Mapping[str, Any], where: str = "shard") -> Task:
    """The task of a manifest's (or checkpoint's) `task` entry, validated again."""
    return _from_spec(dict(entry["spec"]), where)


def describe(task: Task) -> str:
    """`cup (9906893d5d60)`: a task's name and digest, as messages show it."""
    return f"{task.name} ({task.digest()})"


def refuse_mixed(first: tuple[str, Task], other: tuple[str, Task], what: str = "inputs") -> None:
    """Raises when two of a shard's sources are of different tasks (digests differ).

    Args:
        first: (where, task) of the first source.
        other: (where, task) of another.
        what: what is being combined, for the message.

    Raises:
        DatasetError: naming both tasks and both sources.
    """
    (a, ta), (b, tb) = first, other
    if ta.digest() == tb.digest():
        return
    same = " (the same name, different specs: one was edited)" if ta.name == tb.name else ""
    raise DatasetError(
        f"cannot slice {what} of different tasks into one shard: {a} is task {describe(ta)}, {b} is task "
        f"{describe(tb)}{same}; slice each task into its own shard"
    )
