"""Deployment conditions: the pose set run again under fixed, concrete scene changes (`deploy --conditions`).

A condition is one `robot.Scene` with a name ("dim": the lights at 40%; "busy-lab": several changes at once).
A condition file (TOML, docs/lab.md "Conditions") holds named sets of them: `default`, the conditions a recipe
may be chosen on, and `holdout`, other values of the same kinds that nothing is ever chosen on. The built-in
files (lab/conditions/*.toml) say which tasks they are made for; `cup.toml` serves the cup and cup-varied.
Distractors are placed relative to the target and must stay out of the goal's view of it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from demotape.robot import Scene, Task, TaskError, scene_from_dict
from demotape.robot.task.scene_draw import footprint, place_ok, view_lines

from .errors import LabError

CONDITIONS_FORMAT_VERSION = 1


@dataclass(frozen=True)
class Condition:
    """A named, fixed scene change a deployment runs its poses under.

    Attributes:
        name: unique in its set (reports and trial files are keyed by it).
        description: one line for the report.
        scene: the concrete scene (robot.Scene; its fields left out are the task's own).
    """

    name: str
    description: str
    scene: Scene

    def to_dict(self) -> dict[str, Any]:
        """Plain values (a deploy session's `condition` metadata, the report)."""
        return {"name": self.name, "description": self.description, "scene": self.scene.to_dict()}


def _builtin_dir() -> Path:
    return Path(str(resources.files(__package__).joinpath("conditions")))


def builtin_file(task: Task) -> Path | None:
    """The built-in condition file made for `task` (by its name), or None."""
    for path in sorted(_builtin_dir().glob("*.toml")):
        tasks = tomllib.loads(path.read_text()).get("tasks", [])
        if task.name in tasks:
            return path
    return None


def read_conditions(path: Path, task: Task) -> dict[str, list[Condition]]:
    """Every set of a condition file, validated against `task` (one line per bad value).

    Raises:
        LabError: unreadable, or bad values (every one, a line each).
    """
    where = str(path)
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as err:
        raise LabError(f"{where}: cannot read: {err}") from err
    except tomllib.TOMLDecodeError as err:
        raise LabError(f"{where}: not valid TOML: {err}") from None
    errors: list[str] = []
    if raw.get("format_version") != CONDITIONS_FORMAT_VERSION:
        errors.append(f"{where}: format_version = {raw.get('format_version')!r}: must be {CONDITIONS_FORMAT_VERSION}")
    tasks = raw.get("tasks", [])
    if not (isinstance(tasks, list) and all(isinstance(t, str) for t in tasks)):
        errors.append(f"{where}: tasks = {tasks!r}: must be a list of task names")
    sets: dict[str, list[Condition]] = {}
    for set_name, entries in raw.items():
        if set_name in ("format_version", "tasks"):
            continue
        if not (isinstance(entries, list) and entries and all(isinstance(e, dict) for e in entries)):
            errors.append(f"{where}: {set_name}: must be a non-empty list of tables ([[{set_name}]])")
            continue
        sets[set_name] = _read_set(set_name, entries, where, task, errors)
    if "default" not in sets and not errors:
        errors.append(f"{where}: default: is required (a list of [[default]] conditions)")
    if errors:
        raise LabError("\n".join(errors))
    return sets


def _read_set(
    set_name: str, entries: list[dict[str, Any]], where: str, task: Task, errors: list[str]
) -> list[Condition]:
    out: list[Condition] = []
    seen: set[str] = set()
    for i, entry in enumerate(entries):
        key = f"{set_name}[{i}]"
        body = {k: v for k, v in entry.items() if k not in ("name", "description")}
        name, description = entry.get("name"), entry.get("description", "")
        if not isinstance(name, str) or not name or name in seen:
            errors.append(f"{where}: {key}.name = {name!r}: must be a name unique in {set_name}")
            continue
        seen.add(name)
        try:
            scene = scene_from_dict(body, where, f"{key}.")
        except TaskError as err:
            errors.extend(err.lines)
            continue
        errors.extend(_placement(scene, task, f"{where}: {key}"))  # once its values are good
        out.append(Condition(name, str(description), scene))
    return out


def _placement(scene: Scene, task: Task, where: str) -> list[str]:
    """A line per distractor that stands off the table, on another object or in the goal's view of the target."""
    xy = np.asarray(task.target.position)
    lines = view_lines(task, xy, np.radians(task.target.yaw_deg), scene.target_scale)
    taken = [(xy, footprint(task.target) * scene.target_scale)]
    out = []
    for i, d in enumerate(scene.distractors):
        if not place_ok(d, task, xy, taken, lines):
            out.append(
                f"{where}.distractors[{i}].offset = {list(d.offset)}: must stand on the table, clear of the "
                "target and the other distractors, out of the goal's view of the target"
            )
        taken.append((xy + np.asarray(d.offset), d.footprint()[0]))
    return out


def load_conditions(ref: str, task: Task) -> list[Condition]:
    """The conditions `deploy --conditions` names: a set of the task's built-in file ("default", "holdout"),
    one condition of it by name, or a condition file (a path, or a name ending in `.toml`: its default set).

    Raises:
        LabError: nothing of that name, a file that does not read, or bad values.
    """
    if ref.endswith(".toml") or "/" in ref:
        return read_conditions(Path(ref), task)["default"]
    path = builtin_file(task)
    if path is None:
        raise LabError(f"no built-in conditions for task {task.name!r}: give a condition file (docs/lab.md)")
    sets = read_conditions(path, task)
    if ref in sets:
        return sets[ref]
    for conditions in sets.values():
        for c in conditions:
            if c.name == ref:
                return [c]
    names = sorted({c.name for cs in sets.values() for c in cs})
    raise LabError(
        f"no condition set or condition {ref!r} for task {task.name}: sets {', '.join(sets)}; "
        f"conditions {', '.join(names)}"
    )
