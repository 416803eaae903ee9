"""Reading and validating a task spec (robot/task/load.py): one line per bad value, naming file, key and what is valid.

Each value is checked here, then a sim task's geometry in `_task_geometry.py`. The TOML layout (docs/tasks.md)
is also the stored layout: `task_to_dict` writes it and `build_task` reads it back, so a session's copy of its
task is a spec file's content.
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotError
from ..safety import ForceLimit
from ._check_geometry import check_geometry, check_mirror
from ._check_rig import (
    check_force,
    check_force_sensor,
    read_cameras,
    read_object_physics,
    read_physics,
    read_tool,
    read_wrench,
)
from ._check_stages import Rig, read_stages
from ._check_variation import check_target_scale, read_variation
from ._reader import _MISSING, NAME, _is_number, _Reader
from .goal import GoalSpec
from .spec import SHAPES, TASK_FORMAT_VERSION, Movable, Part, SceneObject, StartPose, StartSpec, Task, TaskError

TABLE_X, TABLE_Y = (-0.7, 1.3), (-1.0, 1.0)  # the sim table's top [m]
SIZE_COUNT = {"box": 3, "cylinder": 2, "sphere": 1}
SIZE_MEANING = {"box": "x, y, z extents", "cylinder": "radius, height", "sphere": "radius"}
# The sim's bodies (robot/sim/_mjcf.py): an object of the same name would not compile.
RESERVED = ("base", "flange", "link1", "link2", "link3", "link4", "link5", "link6", "world")


def parse_task(text: str, where: str, base_dir: Path | None) -> Task:
    """A task from TOML text; `where` names it in every error line, `base_dir` resolves relative files."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise TaskError([f"{where}: not valid TOML: {err}"]) from None
    return build_task(raw, where, base_dir)


def _part(r: _Reader, shape_key: str = "shape") -> tuple[Any, Any, Any]:
    rule = f"must be one of {', '.join(SHAPES)}"
    shape = r.get(shape_key, _MISSING, rule)
    if shape is not None and shape not in SHAPES:
        r.bad(shape_key, shape, rule)
        shape = None
    count = SIZE_COUNT.get(shape, 0) if isinstance(shape, str) else 0
    size = r.numbers("size", _MISSING, count, 0.002, 1.0, f" m ({shape}: {SIZE_MEANING.get(shape)})") if count else None
    rgba = r.numbers("rgba", [0.6, 0.6, 0.6, 1.0], 4, 0.0, 1.0)
    return shape, size, rgba


_OBJECT_KEYS = {"name", "shape", "size", "rgba", "position", "yaw_deg", "movable", "part", "mjcf", "mjcf_text"}
_OBJECT_KEYS |= {"mass", "friction", "fixed"}  # a dynamic world's (robot/task/_check_rig.py)


def _body_center(shape: str, size: tuple[float, ...]) -> tuple[float, float, float]:
    """The centre of an object's body geom standing on the table (its frame's z = 0 is the table top)."""
    if shape == "box":
        return (0.0, 0.0, size[2] / 2)
    return (0.0, 0.0, size[1] / 2 if shape == "cylinder" else size[0])


def _object(raw: Any, i: int, where: str, errors: list[str], base_dir: Path | None, physics: Any) -> SceneObject | None:
    r = _Reader(where, errors, raw, f"scene.object[{i}].", _OBJECT_KEYS)
    n0 = len(errors)
    name = r.text("name", pattern=NAME)
    if name in RESERVED:
        r.bad("name", name, f"must not be the name of one of the arm's bodies: {', '.join(RESERVED)}")
    shape, size, rgba = _part(r)
    position = _on_table(r, "position", _MISSING)
    yaw = r.number("yaw_deg", 0.0, -180.0, 180.0, " deg")
    movable = None
    if "movable" in r.table:
        m = _Reader(where, errors, r.table["movable"], r.prefix + "movable.", {"x", "y", "yaw_deg"})
        movable = Movable(
            m.span("x", None, TABLE_X[0], TABLE_X[1], " m"),
            m.span("y", None, TABLE_Y[0], TABLE_Y[1], " m"),
            m.span("yaw_deg", None, -180.0, 180.0, " deg"),
        )
        # Deployment puts the object at its position: outside the range the demos moved it over, it is a
        # place no demo saw.
        at = {"x": position[0], "y": position[1], "yaw_deg": yaw} if position not in (None, _MISSING) else {}
        for axis, value in at.items():
            span = getattr(movable, axis)
            if span is not None and value is not None and not span[0] <= value <= span[1]:
                key = "yaw_deg" if axis == "yaw_deg" else "position"
                shown = value if axis == "yaw_deg" else list(position)
                unit = " deg" if axis == "yaw_deg" else " m"
                r.bad(
                    key,
                    shown,
                    f"must lie in movable.{axis} = [{span[0]:g}, {span[1]:g}]{unit}, the range the demos move it "
                    "over (deployment starts it here)",
                )
    parts: list[Part] = []
    taken = {"body": "the object's own body geom"}
    for j, p in enumerate(r.tables("part", required=False)):
        pr = _Reader(where, errors, p, f"{r.prefix}part[{j}].", {"name", "shape", "size", "center", "rgba"})
        pname = pr.text("name", f"part{j + 1}", pattern=NAME)
        if pname in taken:  # the sim names each geom OBJECT_PART
            pr.bad("name", pname, f"must be unique in the object; {taken[pname]} has it")
        taken.setdefault(pname, f"{r.prefix}part[{j}]")
        pshape, psize, prgba = _part(pr)
        center = pr.numbers("center", _MISSING, 3, -1.0, 1.0, " m")
        if len(errors) == n0:
            parts.append(Part(pname, pshape, psize, center, prgba))
    mjcf = r.text("mjcf_text", None)  # the stored layout's copy of the fragment file
    if "mjcf" in r.table:
        mjcf = _mjcf_file(r, base_dir)
    if mjcf is not None:
        try:
            ET.fromstring(f"<body>{mjcf}</body>")
        except ET.ParseError as err:
            key = "mjcf" if "mjcf" in r.table else "mjcf_text"
            r.bad(key, r.table[key] if key == "mjcf" else _MISSING, f"is not an MJCF fragment of geoms: {err}")
    mass, friction, fixed = read_object_physics(r, physics)
    if len(errors) > n0:
        return None
    body = Part("body", shape, size, _body_center(shape, size), rgba)
    return SceneObject(name, (body, *parts), position, yaw, movable, mjcf, mass, friction, fixed)


def _on_table(r: _Reader, key: str, default: Any) -> Any:
    """An (x, y) [m] on the sim table's top, base frame."""
    x, y = TABLE_X, TABLE_Y
    rule = f"must be [x, y] on the table: x in [{x[0]:g}, {x[1]:g}] m, y in [{y[0]:g}, {y[1]:g}] m"
    value = r.get(key, default, rule)
    if value is None:
        return None
    ok = isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)
    if ok and x[0] <= value[0] <= x[1] and y[0] <= value[1] <= y[1]:
        return (float(value[0]), float(value[1]))
    r.bad(key, value, rule)
    return None


def _mjcf_file(r: _Reader, base_dir: Path | None) -> str | None:
    value = r.text("mjcf")
    if value is None:
        return None
    path = Path(value) if base_dir is None else base_dir / value
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        why = getattr(err, "strerror", None) or err
        r.bad("mjcf", value, f"must be an MJCF fragment file, relative to the spec's folder ({path}: {why})")
        return None


def _poses(r: _Reader, where: str, errors: list[str]) -> dict[str, tuple[StartPose, ...]]:
    sets: dict[str, tuple[StartPose, ...]] = {}
    rule = "must be a table of pose sets ([[poses.default]], [[poses.holdout]], ...)"
    raw = r.get("poses", _MISSING, rule)
    if raw is None:
        return sets
    if not isinstance(raw, dict):
        r.bad("poses", raw, rule)
        return sets
    if "default" not in raw:
        r.bad("poses.default", _MISSING, "is required (a list of [[poses.default]] tables)")
    sr = _Reader(where, errors, raw, "poses.", set(raw))
    for set_name in raw:
        out = []
        names: dict[Any, str] = {}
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
                pose["cup_xy"] = _on_table(pr, "cup_xy", _MISSING)
            if (
                pose["name"] is not None and pose["name"] in names
            ):  # a deploy report keys its rows, and a trial its seed, by the pose's name
                pr.bad("name", pose["name"], f"must be unique in poses.{set_name}; {names[pose['name']]} has it")
            names.setdefault(pose["name"], f"poses.{set_name}[{i}]")
            out.append(StartPose(**pose))  # a bad value is None here, and the spec is refused
        sets[set_name] = tuple(out)
    return sets


def _goal(r: _Reader, names: set[str]) -> GoalSpec | None:
    n0 = len(r.errors)
    d = GoalSpec()
    target = r.text("target")
    if target is not None and names and target not in names:
        r.bad("target", target, f"must name a scene object: {', '.join(sorted(names))}")
    values = {
        "target": target,
        "point": r.numbers("point", _MISSING, 3, -1.0, 1.0, " m"),
        "view": r.direction("view", _MISSING),
        "standoff_m": r.number("standoff_m", _MISSING, 0.02, 1.0, " m"),
        "min_standoff_m": r.number("min_standoff_m", _MISSING, 0.01, 1.0, " m"),
        "max_standoff_m": r.number("max_standoff_m", _MISSING, 0.02, 1.2, " m"),
        "max_offset_m": r.number("max_offset_m", d.max_offset_m, 0.0, 0.2, " m", open_lo=True),
        "max_tilt_deg": r.number("max_tilt_deg", d.max_tilt_deg, 0.0, 60.0, " deg", open_lo=True),
        "yaw_axis": r.numbers("yaw_axis", None, 3, -1.0, 1.0),
        "max_yaw_deg": r.number("max_yaw_deg", d.max_yaw_deg, 0.0, 90.0, " deg", open_lo=True),
        "mirror": r.flag("mirror", False),
        "mirror_axis": r.numbers("mirror_axis", None, 3, -1.0, 1.0),
        "hold_s": r.number("hold_s", d.hold_s, 0.0, 10.0, " s"),
        "time_limit_s": r.number("time_limit_s", d.time_limit_s, 1.0, 600.0, " s"),
    }
    view = values["view"]
    lo, mid, hi = values["min_standoff_m"], values["standoff_m"], values["max_standoff_m"]
    if isinstance(lo, float) and isinstance(hi, float) and lo > hi:
        r.bad("min_standoff_m", lo, f"must be at most goal.max_standoff_m = {hi:g} m")
    elif all(isinstance(v, float) for v in (lo, mid, hi)) and not lo <= mid <= hi:
        r.bad("standoff_m", mid, f"must lie in [min_standoff_m, max_standoff_m] = [{lo:g}, {hi:g}] m")
    yaw_axis = values["yaw_axis"]
    if isinstance(yaw_axis, tuple) and isinstance(view, tuple) and math.hypot(*view) > 1e-6:
        v = np.asarray(view) / math.hypot(*view)
        if float(np.linalg.norm(np.asarray(yaw_axis) - np.dot(yaw_axis, v) * v)) < 1e-3:
            rule = "must be a direction across goal.view (the camera's x axis at the goal), not zero or along the view"
            r.bad("yaw_axis", list(yaw_axis), rule)
    mirror_axis = values["mirror_axis"]
    if isinstance(mirror_axis, tuple) and isinstance(view, tuple) and math.hypot(*view) > 1e-6:
        v = np.asarray(view) / math.hypot(*view)
        if float(np.linalg.norm(np.asarray(mirror_axis) - np.dot(mirror_axis, v) * v)) < 1e-3:
            r.bad("mirror_axis", list(mirror_axis), "must be a direction across goal.view, not zero or along the view")
    if mirror_axis is not None and yaw_axis is not None:
        rule = "is for a goal where yaw is free; with goal.yaw_axis the mirror plane is spanned by goal.view and it"
        r.bad("mirror_axis", list(mirror_axis), rule)
    elif mirror_axis is not None and not values["mirror"]:
        r.bad("mirror_axis", list(mirror_axis), "needs goal.mirror = true")
    elif values["mirror"] and yaw_axis is None and mirror_axis is None:
        r.bad(
            "mirror",
            True,
            "needs goal.yaw_axis, or goal.mirror_axis where yaw is free (the mirror plane is spanned by goal.view "
            "and that axis)",
        )
    if r.absent or len(r.errors) > n0:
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
        _spread(r),
        r.number("tilt_jitter_deg", None, 0.0, 20.0, " deg"),  # absent: None (the teacher's 5 degrees)
    )
    return None if r.absent or len(r.errors) > n0 else start


def _spread(r: _Reader) -> str | None:
    """`start.lateral_spread`: "distance" (the default, stored as None) or "area"."""
    value = r.get("lateral_spread", "distance")
    if value is None or value == "distance":
        return None
    if value != "area":
        r.bad("lateral_spread", value, 'must be "distance" (evenly over the distance) or "area" (over the area)')
        return None
    return "area"


_VOLUME_KEYS = {
    "sphere": ("center", "radius"),
    "cylinder": ("center", "axis", "radius", "half_length"),
    "plane": ("point", "normal"),
}


def _safety(r: _Reader, where: str, errors: list[str]) -> Any:
    """The `[safety]` table (the workspace TOML layout of robot/default_workspace.toml), or None without one."""
    raw = r.get("safety", None)
    if raw is None:
        return None
    n0 = len(errors)
    s = _Reader(where, errors, raw, "safety.", {"combine", "gain", "max_linear", "tilt", "force", *_VOLUME_KEYS})
    if s.absent:
        return None
    combine = s.text("combine", "intersection")
    if isinstance(combine, str) and combine not in ("intersection", "union"):
        s.bad("combine", combine, "must be one of intersection, union")
    s.number("gain", 2.0, 0.0, 100.0, " 1/s", open_lo=True)
    s.number("max_linear", 0.25, 0.0, 2.0, " m/s", open_lo=True)
    volumes = 0
    for kind, keys in _VOLUME_KEYS.items():
        for i, table in enumerate(s.tables(kind, required=False)):
            volumes += 1
            v = _Reader(where, errors, table, f"safety.{kind}[{i}].", set(keys))
            for key in keys:
                if key in ("center", "point"):
                    v.numbers(key, _MISSING, 3, -3.0, 3.0, " m")
                elif key in ("axis", "normal"):
                    v.direction(key, [0.0, 0.0, 1.0] if key == "axis" else _MISSING)
                else:
                    v.number(key, _MISSING, 0.0, 3.0, " m", open_lo=True)
    if not volumes and len(errors) == n0:
        s.bad("", _MISSING, "must hold at least one [[safety.sphere]], [[safety.cylinder]] or [[safety.plane]]")
    if "tilt" in s.table:
        t = _Reader(where, errors, s.table["tilt"], "safety.tilt.", {"max_deg", "gain", "max_angular", "axis"})
        t.number("max_deg", 45.0, 0.0, 180.0, " deg", open_lo=True, open_hi=True)
        t.number("gain", 2.0, 0.0, 100.0, " 1/s", open_lo=True)
        t.number("max_angular", 0.8, 0.0, 10.0, " rad/s", open_lo=True)
        t.direction("axis", [0.0, 0.0, -1.0])
    if "force" in s.table:
        check_force(s)
    if len(errors) > n0:
        return None
    from ..safety import Workspace

    try:
        Workspace.from_dict(raw)
    except RobotError as err:  # anything the key checks above let through
        errors.append(f"{where}: safety: {err}")
        return None
    return raw


def _recipe(raw: Any, where: str, errors: list[str]) -> dict[str, Any] | None:
    """`[recipe]`: how the task is taught, as study preset fields (names and ranges are the lab's to check:
    `demotape.lab.presets.task_recipe`); here each value must be one plain scalar."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        errors.append(f'{where}: recipe = {raw!r}: must be a table of study preset fields (docs/tasks.md, "Recipe")')
        return None
    for key, value in raw.items():
        if not isinstance(value, bool | int | float | str) or (isinstance(value, float) and not math.isfinite(value)):
            errors.append(f"{where}: recipe.{key} = {value!r}: must be one value (true/false, a number or a string)")
    return dict(raw)


def build_task(raw: dict[str, Any], where: str, base_dir: Path | None, stored: bool = False) -> Task:
    """A validated task from its TOML layout (see module docstring); raises TaskError with every bad value."""
    errors: list[str] = []
    top = {"format_version", "name", "description", "sim", "home_joints", "scene", "goal", "start", "safety"}
    top |= {"variation", "recipe", "physics", "tool", "wrench", "camera", "stage"}
    r = _Reader(where, errors, raw, "", top | {"poses", "source"})
    name, description, sim, home = _header(r)
    physics = read_physics(r)
    scene = _Reader(where, errors, r.get("scene", {}), "scene.", {"object"})
    raw_objects = scene.tables("object", required=bool(sim))
    objects = [_object(o, i, where, errors, base_dir, physics) for i, o in enumerate(raw_objects)]
    names = _object_names(raw_objects, where, errors)
    goal_table = r.get("goal", _MISSING, "must be a table ([goal]: target, point, view, the standoffs)")
    goal = _goal(_Reader(where, errors, goal_table, "goal.", set(GoalSpec.__dataclass_fields__)), names)
    start = _start(_Reader(where, errors, r.get("start", {}), "start.", set(StartSpec.__dataclass_fields__)))
    poses = _poses(r, where, errors)
    safety = _safety(r, where, errors)
    variation = read_variation(r.get("variation", None), where, errors)
    if variation is not None and goal is not None:
        check_target_scale(variation, goal, where, errors)
    recipe = _recipe(r.get("recipe", None), where, errors)
    tool = read_tool(r.get("tool", None), where, errors, physics, sim)
    wrench = read_wrench(r.get("wrench", None), where, errors, physics)
    cameras = read_cameras(r)
    if wrench is not None or "wrench" not in raw:  # a bad [wrench] is its own lines
        check_force_sensor(safety, wrench, sim, where, errors)
    force = safety.get("force") if isinstance(safety, dict) else None
    limit = force.get("max_force", ForceLimit.max_force) if isinstance(force, dict) else None
    max_force = float(limit) if isinstance(limit, int | float) else None
    stages = read_stages(r, Rig(names, tool, wrench, sim, set(raw), (TABLE_X, TABLE_Y), max_force), _goal)
    if errors:
        raise TaskError(errors)
    assert goal is not None and start is not None and cameras is not None and stages is not None
    kept = tuple(o for o in objects if o is not None)
    source = where if not stored else str(raw.get("source") or where)
    rig = {"physics": physics, "tool": tool, "wrench": wrench, "cameras": cameras, "stages": stages}
    task = Task(name, description, kept, goal, start, poses, safety, home, sim, source, variation, recipe, **rig)
    # The whole task's checks, once each value is known to be good.
    if goal.mirror:
        check_mirror(task, where, errors)
    if sim:
        check_geometry(task, where, errors)
    if errors:
        raise TaskError(errors)
    return task


def _header(r: _Reader) -> tuple[Any, Any, Any, Any]:
    """The spec's top-level values: (name, description, sim, home_joints [rad]), its format_version checked."""
    rule = f"must be {TASK_FORMAT_VERSION} (this demotape reads task format {TASK_FORMAT_VERSION})"
    version = r.get("format_version", _MISSING, rule)
    if version is not None and not (type(version) is int and version == TASK_FORMAT_VERSION):
        r.bad("format_version", version, rule)
    name = r.text("name", pattern=NAME)
    description = r.text("description", "")
    sim = r.flag("sim", True)
    home = r.numbers("home_joints", None, 6, -2 * math.pi, 2 * math.pi, " rad")
    return name, description, sim, home


def _object_names(raw_objects: list[Any], where: str, errors: list[str]) -> set[str]:
    """Every scene object's name, a bad object's too (the goal's target check then does not repeat its error);
    a name given twice is refused."""
    first: dict[str, int] = {}
    for i, o in enumerate(raw_objects):
        n = o.get("name")
        if isinstance(n, str) and n in first:
            errors.append(
                f"{where}: scene.object[{i}].name = {n!r}: must be unique in the scene; scene.object[{first[n]}] has it"
            )
        elif isinstance(n, str):
            first[n] = i
    return set(first)
