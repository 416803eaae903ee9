"""A task as data: the scene, the target, the goal, the demo starts and the evaluation poses (docs/tasks.md).

`load_task("cup")` gives a built-in (robot/task/builtin/NAME.toml); `load_task("my_task.toml")` reads a file. Every
bad value is reported on a line of its own naming the file, the key and what is valid (`TaskError`), and
nothing downstream starts on a bad spec. This module imports no simulator: the CLI and every room read
tasks without MuJoCo.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from ._check import build_task, parse_task
from ._check_variation import read_scene
from .scene import Scene
from .spec import (
    DEFAULT_TASK,
    SHAPES,
    TASK_FORMAT_VERSION,
    Movable,
    Part,
    SceneObject,
    StartPose,
    StartSpec,
    Task,
    TaskError,
    task_to_dict,
)

__all__ = [
    "DEFAULT_TASK",
    "SHAPES",
    "TASK_FORMAT_VERSION",
    "Movable",
    "Part",
    "SceneObject",
    "StartPose",
    "StartSpec",
    "Task",
    "TaskError",
    "builtin_names",
    "builtin_text",
    "load_task",
    "scene_from_dict",
    "task_from_dict",
    "task_to_dict",
]


def _builtin_dir() -> Path:
    """robot/task/builtin/: the built-in specs and the files they name (an `mjcf` fragment is relative to it)."""
    return Path(str(resources.files(__package__).joinpath("builtin")))


def builtin_names() -> list[str]:
    """The built-in tasks' names, sorted."""
    return sorted(p.name[: -len(".toml")] for p in _builtin_dir().iterdir() if p.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    """A built-in task's TOML text.

    Raises:
        TaskError: no built-in task has that name.
    """
    if name not in builtin_names():
        raise TaskError([f"no built-in task {name!r}; built in: {', '.join(builtin_names())} (or give a TOML file)"])
    return (_builtin_dir() / f"{name}.toml").read_text()


def load_task(ref: str | Path | None = None) -> Task:
    """A task from a built-in name or a TOML file (None: the paper's cup task).

    Raises:
        TaskError: the name or file is unknown, or the spec has bad values (one line each).
    """
    ref = DEFAULT_TASK if ref is None else ref
    text = str(ref)
    if not text.endswith(".toml") and "/" not in text and text in builtin_names():
        return parse_task(builtin_text(text), f"builtin:{text}", _builtin_dir())
    path = Path(ref)
    if not path.exists():
        if path.suffix != ".toml" and "/" not in text:
            raise TaskError([f"no task {text!r}: built in are {', '.join(builtin_names())}, or give a TOML file"])
        raise TaskError([f"{path}: no such task file"])
    try:
        raw_text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise TaskError([f"{path}: cannot read: {err}"]) from err
    return parse_task(raw_text, str(path), path.parent)


def task_from_dict(raw: dict[str, Any]) -> Task:
    """A task back from `Task.to_dict()` (a session's, shard's or checkpoint's copy), validated again."""
    return build_task(raw, str(raw.get("source") or "stored task"), None, stored=True)


def scene_from_dict(raw: dict[str, Any], where: str = "scene", prefix: str = "") -> Scene:
    """A concrete scene from `Scene.to_dict()`'s layout (a `/scene` message, a deployment condition), validated.

    Raises:
        TaskError: a bad value (one line each, naming the file `where` and the key after `prefix`).
    """
    errors: list[str] = []
    scene = read_scene(raw, where, errors, prefix)
    if errors or scene is None:
        raise TaskError(errors or [f"{where}: must be a table"])
    return scene
