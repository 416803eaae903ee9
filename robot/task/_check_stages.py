"""Reading and validating a task's `[[stage]]` tables (robot/task/stages.py, docs/tasks.md "World goals and
stages"): one line per bad value, as the rest of the spec (`_check.py`).

Each stage has a unique `name`, a `kind` (view, place, force, grasp), its goal's keys and an optional
`time_limit_s`. Checked against the rest of the spec: each named object is a scene object, a place region
lies on the table, a force range lies within what the wrist sensor reads (and a sim task has a sensor and a
tool to press with), a grasp has a gripper.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ._reader import _MISSING, NAME, _Reader
from .goal import GoalSpec
from .rig import ToolSpec, WrenchSpec
from .stages import STAGE_KINDS, ForceGoal, GraspGoal, PlaceGoal, Stage, StageGoal

_COMMON = {"name", "kind", "time_limit_s"}
_KEYS = {
    "view": set(GoalSpec.__dataclass_fields__) - {"time_limit_s"},
    "place": set(PlaceGoal.__dataclass_fields__),
    "force": set(ForceGoal.__dataclass_fields__),
    "grasp": set(GraspGoal.__dataclass_fields__),
}
MAX_FORCE_N = 5000.0  # the largest force range a [wrench] may have [N]


Span = tuple[float, float]


class Rig:
    """What the stages' goals need of the rest of the spec: the scene's object names, the tool and the sensor
    (None where absent or bad: `given` says which tables the spec has), whether it is a sim task, and the
    table's top (x, y ranges [m], base frame), and the force limit's largest force [N] (`[safety.force]`
    max_force; None without one)."""

    def __init__(
        self,
        names: set[str],
        tool: ToolSpec | None,
        wrench: WrenchSpec | None,
        sim: Any,
        given: set[str],
        table: tuple[Span, Span],
        max_force: float | None = None,
    ) -> None:
        self.names, self.tool, self.wrench, self.sim, self.given = names, tool, wrench, sim, given
        self.table, self.max_force = table, max_force


def read_stages(
    r: _Reader, rig: Rig, read_view: Callable[[_Reader, set[str]], GoalSpec | None]
) -> tuple[Stage, ...] | None:
    """The `[[stage]]` list, () without one, None with a bad value (each reported); `read_view` reads a view
    goal's keys as `[goal]`'s are read."""
    n0 = len(r.errors)
    stages: list[Stage] = []
    first: dict[str, int] = {}
    for i, raw in enumerate(r.tables("stage", required=False)):
        kind = raw.get("kind")
        known = _COMMON | (_KEYS[kind] if isinstance(kind, str) and kind in _KEYS else set().union(*_KEYS.values()))
        s = _Reader(r.where, r.errors, raw, f"stage[{i}].", known)
        name = s.text("name", pattern=NAME)
        if name in first:
            s.bad("name", name, f"must be unique among the stages; stage[{first[name]}] has it")
        if name is not None:
            first.setdefault(name, i)
        kind = s.choice("kind", _MISSING, STAGE_KINDS)
        limit = s.number("time_limit_s", None, 1.0, 600.0, " s")
        goal: StageGoal | None = None
        if kind == "view":
            table = {k: v for k, v in raw.items() if k not in _COMMON}
            goal = read_view(_Reader(r.where, r.errors, table, s.prefix, _KEYS["view"]), rig.names)
        elif kind is not None:
            goal = _READ[kind](s, rig)
        if goal is not None and len(r.errors) == n0:
            stages.append(Stage(name, goal, limit))
    return None if len(r.errors) > n0 else tuple(stages)


def _target(s: _Reader, rig: Rig, key: str = "target") -> Any:
    value = s.text(key, pattern=NAME) if key == "target" else s.text(key, None, pattern=NAME)
    if value is not None and rig.names and value not in rig.names:
        s.bad(key, value, f"must name a scene object: {', '.join(sorted(rig.names))}")
        return None
    return value


def _place(s: _Reader, rig: Rig) -> PlaceGoal | None:
    (table_x, table_y), n0 = rig.table, len(s.errors)
    d = PlaceGoal("x")
    target, inside = _target(s, rig), _target(s, rig, "inside")
    center = s.numbers("center", None, 2, -3.0, 3.0, " m (x, y on the table, base frame)")
    size = s.numbers("size", None, 2, 0.005, 2.0, " m (extents along x, y)")
    values: dict[str, Any] = {
        "target": target,
        "center": center,
        "size": size,
        "inside": inside,
        "tolerance_m": s.number("tolerance_m", d.tolerance_m, 0.0, 0.2, " m"),
        "yaw_deg": s.number("yaw_deg", None, -180.0, 180.0, " deg"),
        "yaw_tolerance_deg": s.number("yaw_tolerance_deg", d.yaw_tolerance_deg, 0.0, 180.0, " deg", open_lo=True),
        "yaw_symmetry": s.integer("yaw_symmetry", None, 1, 12),
        "hold_s": s.number("hold_s", d.hold_s, 0.0, 10.0, " s"),
    }
    region = "center and size (a rectangle on the table) or inside (another scene object's footprint)"
    given = [k for k in ("center", "size", "inside") if k in s.table]
    if given not in (["center", "size"], ["inside"]):
        s.bad("", _MISSING, f"a place goal needs one region: {region}; it has {', '.join(given) or 'none'}")
    elif inside is not None and inside == target:
        s.bad("inside", inside, "must name another object than stage's target (an object is not inside itself)")
    elif center is not None and size is not None:
        xs = (center[0] - size[0] / 2, center[0] + size[0] / 2)
        ys = (center[1] - size[1] / 2, center[1] + size[1] / 2)
        if xs[0] < table_x[0] or xs[1] > table_x[1] or ys[0] < table_y[0] or ys[1] > table_y[1]:
            s.bad(
                "center",
                list(center),
                f"with size = {list(size)} the region spans x [{xs[0]:g}, {xs[1]:g}] m, y [{ys[0]:g}, {ys[1]:g}] m: "
                f"it must lie on the table, x in [{table_x[0]:g}, {table_x[1]:g}] m, y in [{table_y[0]:g}, "
                f"{table_y[1]:g}] m",
            )
    return None if len(s.errors) > n0 else PlaceGoal(**values)


def _force(s: _Reader, rig: Rig) -> ForceGoal | None:
    n0 = len(s.errors)
    target = _target(s, rig)
    lo = s.number("min_n", _MISSING, 0.0, MAX_FORCE_N, " N", open_lo=True)
    hi = s.number("max_n", _MISSING, 0.0, MAX_FORCE_N, " N", open_lo=True)
    hold = s.number("hold_s", ForceGoal("x", 1.0, 1.0).hold_s, 0.0, 10.0, " s")
    if lo is not None and hi is not None and lo > hi:
        s.bad("min_n", s.table["min_n"], f"must be at most {s.prefix}max_n = {hi:g} N")
    if rig.wrench is not None and hi is not None and hi > rig.wrench.range_force:
        s.bad(
            "max_n",
            s.table["max_n"],
            f"must be at most wrench.range_force = {rig.wrench.range_force:g} N (the sensor saturates there, "
            "so a larger force is never read)",
        )
    if rig.max_force is not None and lo is not None and lo >= rig.max_force:
        s.bad(
            "min_n",
            s.table["min_n"],
            f"must be below safety.force.max_force = {rig.max_force:g} N (the force limit retreats before the tool "
            "presses that hard)",
        )
    if rig.sim and rig.wrench is None and "wrench" not in rig.given:
        s.bad("kind", "force", "needs a wrist force/torque sensor to read the force: a [wrench] table")
    if rig.sim and rig.tool is None and "tool" not in rig.given:
        s.bad("kind", "force", "needs a [tool] to press with (only the tool collides; the arm's links do not)")
    return None if len(s.errors) > n0 else ForceGoal(target, lo, hi, hold)


def _grasp(s: _Reader, rig: Rig) -> GraspGoal | None:
    n0 = len(s.errors)
    d = GraspGoal("x")
    target = _target(s, rig)
    lift = s.number("lift_m", d.lift_m, 0.0, 1.0, " m (the base above the table top)", open_lo=True)
    hold = s.number("hold_s", d.hold_s, 0.0, 10.0, " s")
    if (rig.tool is None and "tool" not in rig.given) or (rig.tool is not None and not rig.tool.has_gripper):
        have = "none" if rig.tool is None else f'kind = "{rig.tool.kind}"'
        s.bad("kind", "grasp", f'needs a gripper: a [tool] with kind = "gripper" (the task\'s tool: {have})')
    return None if len(s.errors) > n0 else GraspGoal(target, lift, hold)


_READ: dict[str, Callable[[_Reader, Rig], StageGoal | None]] = {"place": _place, "force": _force, "grasp": _grasp}
