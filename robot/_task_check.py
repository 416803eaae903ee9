"""Reading and validating a task spec (robot/task.py): one line per bad value, naming file, key and what is valid.

The TOML layout (docs/tasks.md) is also the stored layout: `task_to_dict` writes it and `build_task` reads it
back, so a session's copy of its task is a spec file's content.
"""

from __future__ import annotations

import math
import re
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from .goal import GoalSpec, _across
from .task_spec import SHAPES, TASK_FORMAT_VERSION, Movable, Part, SceneObject, StartSpec, Task, TaskError

SHOULDER = (0.0, 0.0, 0.1625)  # the UR5e's shoulder in the base frame [m]
REACH_M = 0.85  # the UR5e's reach from the shoulder [m]
TABLE_X, TABLE_Y = (-0.7, 1.3), (-1.0, 1.0)  # the sim table's top [m]
SIZE_COUNT = {"box": 3, "cylinder": 2, "sphere": 1}
_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
_MISSING = object()


class _Reader:
    """Typed, range-checked reads of one table; each bad value appends one line to `errors`."""

    def __init__(self, where: str, errors: list[str], table: Any, prefix: str, known: set[str]) -> None:
        self.where, self.errors, self.prefix = where, errors, prefix
        self.table = table if isinstance(table, dict) else {}
        if not isinstance(table, dict):
            self.bad("", table, "must be a table")
        for key in sorted(set(self.table) - known):
            self.errors.append(f"{where}: unknown key {prefix}{key}; valid keys: {', '.join(sorted(known))}")

    def bad(self, key: str, value: Any, rule: str) -> None:
        name = (self.prefix + key).rstrip(".") or "(top level)"
        shown = "" if value is _MISSING else f" = {value!r}"
        self.errors.append(f"{self.where}: {name}{shown}: {rule}")

    def get(self, key: str, default: Any = _MISSING) -> Any:
        value = self.table.get(key, default)
        if value is _MISSING:
            self.bad(key, _MISSING, "is required")
        return value

    def number(self, key: str, default: Any, lo: float, hi: float, unit: str = "", open_lo: bool = False) -> Any:
        value = self.get(key, default)
        if value is _MISSING or value is None:
            return value
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        if ok and (value > lo if open_lo else value >= lo) and value <= hi:
            return float(value)
        self.bad(key, value, f"must be a number in {'(' if open_lo else '['}{lo:g}, {hi:g}]{unit}")
        return None

    def numbers(self, key: str, default: Any, count: int, lo: float, hi: float, unit: str = "") -> Any:
        value = self.get(key, default)
        if value is _MISSING or value is None:
            return value
        ok = isinstance(value, list) and len(value) == count
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) and lo <= v <= hi for v in value)
        if ok:
            return tuple(float(v) for v in value)
        self.bad(key, value, f"must be {count} number{'s' if count > 1 else ''} in [{lo:g}, {hi:g}]{unit}")
        return None

    def span(self, key: str, default: Any, lo: float, hi: float, unit: str = "") -> Any:
        value = self.numbers(key, default, 2, lo, hi, unit)
        if value is not None and value is not _MISSING and value[0] > value[1]:
            self.bad(key, list(value), "must be [low, high] with low <= high")
            return None
        return value

    def text(self, key: str, default: Any = _MISSING, pattern: re.Pattern[str] | None = None) -> Any:
        value = self.get(key, default)
        if value is _MISSING or value is None:
            return value
        if not isinstance(value, str) or (pattern is not None and not pattern.match(value)):
            rule = "must be text" if pattern is None else "must be lowercase letters, digits, - or _ (1-64)"
            self.bad(key, value, rule)
            return None
        return value

    def flag(self, key: str, default: bool) -> Any:
        value = self.get(key, default)
        if not isinstance(value, bool):
            self.bad(key, value, "must be true or false")
            return None
        return value

    def tables(self, key: str, required: bool) -> list[Any]:
        value = self.get(key, _MISSING if required else [])
        if value is _MISSING:
            return []
        if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
            self.bad(
                key,
                value if not isinstance(value, list) else f"{len(value)} entries",
                "must be a non-empty list of tables",
            )
            return []
        return value


def parse_task(text: str, where: str, base_dir: Path | None) -> Task:
    """A task from TOML text; `where` names it in every error line, `base_dir` resolves relative files."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise TaskError([f"{where}: not valid TOML: {err}"]) from None
    return build_task(raw, where, base_dir)


def _part(r: _Reader, shape_key: str = "shape") -> tuple[Any, Any, Any]:
    shape = r.get(shape_key)
    if shape is not _MISSING and shape not in SHAPES:
        r.bad(shape_key, shape, f"must be one of {', '.join(SHAPES)}")
        shape = None
    count = SIZE_COUNT.get(shape, 0) if isinstance(shape, str) else 0
    size = r.numbers("size", _MISSING, count, 0.002, 1.0, " m") if count else None
    rgba = r.numbers("rgba", [0.6, 0.6, 0.6, 1.0], 4, 0.0, 1.0)
    return shape, size, rgba


def _body_center(shape: str, size: tuple[float, ...]) -> tuple[float, float, float]:
    """The centre of an object's body geom standing on the table (its frame's z = 0 is the table top)."""
    if shape == "box":
        return (0.0, 0.0, size[2] / 2)
    return (0.0, 0.0, size[1] / 2 if shape == "cylinder" else size[0])


def _object(raw: Any, i: int, where: str, errors: list[str], base_dir: Path | None) -> SceneObject | None:
    keys = {"name", "shape", "size", "rgba", "position", "yaw_deg", "movable", "part", "mjcf", "mjcf_text"}
    r = _Reader(where, errors, raw, f"scene.object[{i}].", keys)
    n0 = len(errors)
    name = r.text("name", pattern=_NAME)
    shape, size, rgba = _part(r)
    position = r.numbers("position", _MISSING, 2, -1.0, 1.3, " m (on the table)")
    if position is not None and position is not _MISSING and not TABLE_Y[0] <= position[1] <= TABLE_Y[1]:
        r.bad("position", list(position), f"y must be in [{TABLE_Y[0]:g}, {TABLE_Y[1]:g}] m (on the table)")
    yaw = r.number("yaw_deg", 0.0, -180.0, 180.0, " deg")
    movable = None
    if "movable" in r.table:
        m = _Reader(where, errors, r.table["movable"], r.prefix + "movable.", {"x", "y", "yaw_deg"})
        movable = Movable(
            m.span("x", None, TABLE_X[0], TABLE_X[1], " m"),
            m.span("y", None, TABLE_Y[0], TABLE_Y[1], " m"),
            m.span("yaw_deg", None, -180.0, 180.0, " deg"),
        )
    parts: list[Part] = []
    for j, p in enumerate(r.tables("part", required=False)):
        pr = _Reader(where, errors, p, f"{r.prefix}part[{j}].", {"name", "shape", "size", "center", "rgba"})
        pname = pr.text("name", f"part{j + 1}", pattern=_NAME)
        pshape, psize, prgba = _part(pr)
        center = pr.numbers("center", _MISSING, 3, -1.0, 1.0, " m")
        if len(errors) == n0:
            parts.append(Part(pname, pshape, psize, center, prgba))
    mjcf = r.table.get("mjcf_text")
    if "mjcf" in r.table:
        mjcf = _mjcf_file(r, base_dir)
    if mjcf is not None:
        try:
            ET.fromstring(f"<body>{mjcf}</body>")
        except ET.ParseError as err:
            r.bad("mjcf", r.table.get("mjcf", "(stored)"), f"is not an MJCF fragment of geoms: {err}")
    if len(errors) > n0:
        return None
    body = Part("body", shape, size, _body_center(shape, size), rgba)
    return SceneObject(name, (body, *parts), position, yaw, movable, mjcf)


def _mjcf_file(r: _Reader, base_dir: Path | None) -> str | None:
    value = r.text("mjcf")
    if value is None:
        return None
    path = Path(value) if base_dir is None else base_dir / value
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        r.bad("mjcf", value, f"must be a readable MJCF fragment file ({getattr(err, 'strerror', err)})")
        return None


def _poses(r: _Reader, where: str, errors: list[str]) -> dict[str, tuple[dict[str, Any], ...]]:
    sets: dict[str, tuple[dict[str, Any], ...]] = {}
    raw = r.get("poses")
    if raw is _MISSING:
        return sets
    if not isinstance(raw, dict):
        r.bad("poses", raw, "must be a table of pose sets ([[poses.default]], [[poses.holdout]])")
        return sets
    if "default" not in raw:
        r.bad("poses.default", _MISSING, "is required (a list of [[poses.default]] tables)")
    sr = _Reader(where, errors, raw, "poses.", set(raw))
    for set_name in raw:
        out = []
        for i, p in enumerate(sr.tables(set_name, required=True)):
            keys = {"name", "offset", "tilt", "yaw", "cup_xy"}
            pr = _Reader(where, errors, p, f"poses.{set_name}[{i}].", keys)
            pose = {
                "name": pr.text("name", f"{set_name}-{i + 1}"),
                "offset": pr.numbers("offset", _MISSING, 3, -0.6, 0.6, " m"),
                "tilt": pr.numbers("tilt", [0.0, 0.0], 2, -60.0, 60.0, " deg"),
                "yaw": pr.number("yaw", 0.0, -180.0, 180.0, " deg"),
            }
            if "cup_xy" in p:
                pose["cup_xy"] = pr.numbers("cup_xy", _MISSING, 2, -1.0, 1.3, " m")
            out.append({k: list(v) if isinstance(v, tuple) else v for k, v in pose.items()})
        sets[set_name] = tuple(out)
    return sets


def _goal(r: _Reader, names: set[str]) -> GoalSpec | None:
    n0 = len(r.errors)
    d = GoalSpec()
    target = r.text("target")
    if target is not None and target is not _MISSING and names and target not in names:
        r.bad("target", target, f"must name a scene object: {', '.join(sorted(names))}")
    values = {
        "target": target,
        "point": r.numbers("point", _MISSING, 3, -1.0, 1.0, " m"),
        "view": r.numbers("view", _MISSING, 3, -1.0, 1.0),
        "standoff_m": r.number("standoff_m", _MISSING, 0.02, 1.0, " m"),
        "min_standoff_m": r.number("min_standoff_m", _MISSING, 0.01, 1.0, " m"),
        "max_standoff_m": r.number("max_standoff_m", _MISSING, 0.02, 1.2, " m"),
        "max_offset_m": r.number("max_offset_m", d.max_offset_m, 0.0, 0.2, " m", open_lo=True),
        "max_tilt_deg": r.number("max_tilt_deg", d.max_tilt_deg, 0.0, 60.0, " deg", open_lo=True),
        "yaw_axis": r.numbers("yaw_axis", None, 3, -1.0, 1.0),
        "max_yaw_deg": r.number("max_yaw_deg", d.max_yaw_deg, 0.0, 90.0, " deg", open_lo=True),
        "hold_s": r.number("hold_s", d.hold_s, 0.0, 10.0, " s"),
        "time_limit_s": r.number("time_limit_s", d.time_limit_s, 1.0, 600.0, " s"),
    }
    view = values["view"]
    if isinstance(view, tuple) and math.hypot(*view) < 1e-6:
        r.bad("view", list(view), "must be a non-zero direction")
    lo, mid, hi = values["min_standoff_m"], values["standoff_m"], values["max_standoff_m"]
    if all(isinstance(v, float) for v in (lo, mid, hi)) and not lo <= mid <= hi:
        r.bad("standoff_m", mid, f"must lie in [min_standoff_m, max_standoff_m] = [{lo:g}, {hi:g}] m")
    yaw_axis = values["yaw_axis"]
    if isinstance(yaw_axis, tuple) and isinstance(view, tuple) and math.hypot(*view) > 1e-6:
        v = np.asarray(view) / math.hypot(*view)
        if float(np.linalg.norm(np.asarray(yaw_axis) - np.dot(yaw_axis, v) * v)) < 1e-3:
            r.bad("yaw_axis", list(yaw_axis), "must point across the view (the camera's x axis), not along it")
    if len(r.errors) > n0:
        return None
    return GoalSpec(**values)


def _start(r: _Reader) -> StartSpec | None:
    n0 = len(r.errors)
    d = StartSpec()
    start = StartSpec(
        r.span("lateral_m", list(d.lateral_m), 0.0, 1.0, " m"),
        r.span("standoff_m", list(d.standoff_m), 0.01, 1.2, " m"),
        r.number("tilt_deg", d.tilt_deg, 0.0, 60.0, " deg"),
        r.number("yaw_deg", d.yaw_deg, 0.0, 180.0, " deg"),
        r.number("move_probability", d.move_probability, 0.0, 1.0, ""),
    )
    return start if len(r.errors) == n0 else None


def build_task(raw: dict[str, Any], where: str, base_dir: Path | None, stored: bool = False) -> Task:
    """A validated task from its TOML layout (see module docstring); raises TaskError with every bad value."""
    errors: list[str] = []
    top = {"format_version", "name", "description", "sim", "home_joints", "scene", "goal", "start", "safety"}
    r = _Reader(where, errors, raw, "", top | {"poses", "source"})
    version = r.get("format_version")
    if version is not _MISSING and version != TASK_FORMAT_VERSION:
        r.bad(
            "format_version",
            version,
            f"must be {TASK_FORMAT_VERSION} (this demotape reads task format {TASK_FORMAT_VERSION})",
        )
    name = r.text("name", pattern=_NAME)
    description = r.text("description", "")
    sim = r.flag("sim", True)
    home = r.numbers("home_joints", None, 6, -2 * math.pi, 2 * math.pi, " rad")
    scene = _Reader(where, errors, r.get("scene", {}), "scene.", {"object"})
    objects = [_object(o, i, where, errors, base_dir) for i, o in enumerate(scene.tables("object", required=bool(sim)))]
    names = [o.name for o in objects if o is not None]
    for dup in sorted({n for n in names if names.count(n) > 1}):
        errors.append(f"{where}: scene.object name {dup!r} is used twice; names must be unique")
    goal = _goal(_Reader(where, errors, r.get("goal"), "goal.", set(GoalSpec.__dataclass_fields__)), set(names))
    start = _start(_Reader(where, errors, r.get("start", {}), "start.", set(StartSpec.__dataclass_fields__)))
    poses = _poses(r, where, errors)
    safety = r.get("safety", None)
    workspace = None
    if safety is not None:
        from .safety import Workspace

        try:
            workspace = Workspace.from_dict(safety) if isinstance(safety, dict) else None
            if workspace is None:
                r.bad("safety", safety, "must be a table in the workspace TOML layout (docs/architecture.md)")
        except Exception as err:  # the workspace reports its own kinds of bad value
            errors.append(f"{where}: safety: {err}")
    if errors:
        raise TaskError(errors)
    assert goal is not None and start is not None
    task = Task(
        name,
        description,
        tuple(o for o in objects if o is not None),
        goal,
        start,
        poses,
        safety,
        home,
        sim,
        where if not stored else str(raw.get("source") or where),
    )
    if sim:
        _check_geometry(task, where, errors)
    if errors:
        raise TaskError(errors)
    return task


def _target_placements(task: Task) -> list[tuple[tuple[float, float], float]]:
    """The target at its position and at the corners of its movable range: ((x, y), yaw [rad])."""
    t = task.target
    mov = t.movable or Movable()
    xs = mov.x or (t.position[0],)
    ys = mov.y or (t.position[1],)
    yaws = mov.yaw_deg or (t.yaw_deg,)
    out = [(t.position, math.radians(t.yaw_deg))]
    out += [((x, y), math.radians(a)) for x in xs for y in ys for a in yaws]
    return out


def _check_geometry(task: Task, where: str, errors: list[str]) -> None:
    """The goal within the arm's reach and the workspace; the demo starts and the poses inside too."""
    ws = task.workspace()
    shoulder = np.asarray(SHOULDER)
    goal = task.goal
    for (x, y), yaw in _target_placements(task):
        p = goal.aim(np.array([x, y, 0.0]), yaw)
        reach = float(np.linalg.norm(p - shoulder))
        at = f"target at ({x:g}, {y:g}) m, yaw {math.degrees(yaw):g} deg"
        if reach > REACH_M:
            errors.append(
                f"{where}: goal: the camera's goal for the {at} is {reach:.2f} m from the shoulder; the arm reaches "
                f"{REACH_M:g} m (move scene.object '{task.target.name}' or shorten goal.standoff_m)"
            )
            return
        if not ws.contains(p):
            errors.append(
                f"{where}: goal: the camera's goal for the {at} ({', '.join(f'{v:.2f}' for v in p)}) m is outside "
                "the safety workspace (widen [safety] or change the goal)"
            )
            return
    rng = np.random.default_rng(0)
    x, y = task.target.position
    frame = goal.frame(np.array([x, y, 0.0]), math.radians(task.target.yaw_deg))
    look = goal.aim(np.array([x, y, 0.0]), math.radians(task.target.yaw_deg)) + goal.standoff_m * frame.view
    inside = 0
    n = 300
    for _ in range(n):
        r, phi, h = (
            rng.uniform(*task.start.lateral_m),
            rng.uniform(-math.pi, math.pi),
            rng.uniform(*task.start.standoff_m),
        )
        pos = look + r * math.cos(phi) * frame.u + r * math.sin(phi) * frame.v + h * frame.up
        inside += ws.distance(pos) < -0.02 and float(np.linalg.norm(pos - shoulder)) <= REACH_M
    if inside < 0.05 * n:
        errors.append(
            f"{where}: start: only {inside} of {n} demo starts drawn from start.lateral_m {list(task.start.lateral_m)} "
            f"and start.standoff_m {list(task.start.standoff_m)} lie inside the safety workspace and the arm's reach "
            "(need 5%): narrow the ranges or widen [safety]"
        )
    u, v = _across(frame.view)
    for set_name, poses in task.poses.items():
        for i, pose in enumerate(poses):
            o = pose["offset"]
            p = goal.aim(np.array([x, y, 0.0]), math.radians(task.target.yaw_deg))
            p = p + o[0] * u + o[1] * v + o[2] * frame.up
            if float(np.linalg.norm(p - shoulder)) > REACH_M:
                errors.append(
                    f"{where}: poses.{set_name}[{i}].offset = {o}: the start is "
                    f"{float(np.linalg.norm(p - shoulder)):.2f} m from the shoulder; the arm reaches {REACH_M:g} m"
                )
