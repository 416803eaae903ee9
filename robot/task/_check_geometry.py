"""A sim task's geometry, checked once every value of its spec is good (robot/task/_check.py, docs/tasks.md):
the goal within the arm's reach, the safety workspace and its tilt limit wherever the target goes, enough demo
starts inside, every evaluation pose's start within reach. Each failure is one line naming the key at fault.
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from ..geometry import draw_start
from ..safety import Workspace
from ..types import FloatArray
from .spec import Task

SHOULDER = (0.0, 0.0, 0.1625)  # the UR5e's shoulder in the base frame [m]
REACH_M = 0.85  # the UR5e's reach from the shoulder [m]
_AT_SHOULDER = f"from the shoulder ({', '.join(f'{c:g}' for c in SHOULDER)}) m"


def _target_placements(task: Task) -> list[tuple[tuple[float, float], float, bool]]:
    """The target at its position and at the corners of its movable range: ((x, y), yaw [rad], is a corner)."""
    t = task.target
    out = [(t.position, math.radians(t.yaw_deg), False)]
    if t.movable is None:
        return out
    xs = t.movable.x or (t.position[0],)
    ys = t.movable.y or (t.position[1],)
    yaws = t.movable.yaw_deg or (t.yaw_deg,)
    return out + [((x, y), math.radians(a), True) for x in xs for y in ys for a in yaws]


def _outside(ws: Workspace, p: FloatArray) -> str:
    """Which of the workspace's volumes a point is outside of, and whether it is under the table, as a clause."""
    names = {"Sphere": "sphere", "Cylinder": "cylinder", "Plane": "plane"}
    counts: dict[str, int] = {}
    out = []
    for volume in ws.volumes:
        kind = names.get(type(volume).__name__, type(volume).__name__.lower())
        index = counts.get(kind, 0)
        counts[kind] = index + 1
        if volume.sdf(p) > 0:
            out.append(f"safety.{kind}[{index}] by {volume.sdf(p):.3f} m")
    clause = f": outside {', '.join(out)}" if out and ws.combine == "intersection" else ""
    if float(p[2]) < 0:
        clause += " (it is under the table: does goal.view point up? It points from the camera to the target)"
    return clause


def check_geometry(task: Task, where: str, errors: list[str]) -> None:
    """The goal within the arm's reach and the workspace; the demo starts and the poses inside too."""
    ws = task.workspace()
    goal_fault = _goal_fault(task, ws, where)
    if goal_fault is not None:  # one line for the goal: the starts and poses around it are not checked
        errors.append(goal_fault)
        return
    starts_fault = _starts_fault(task, ws, where)
    if starts_fault is not None:
        errors.append(starts_fault)
    errors.extend(_pose_faults(task, where))


def _goal_fault(task: Task, ws: Workspace, where: str) -> str | None:
    """The first placement of the target (its position, then its movable range's corners) that puts the camera's
    goal out of reach, outside the workspace or past its tilt limit, as one error line; None where none does."""
    goal = task.goal
    key = f"scene.object[{next(i for i, o in enumerate(task.objects) if o.name == goal.target)}]"
    for (x, y), yaw, corner in _target_placements(task):
        if corner and task.target.movable is not None:
            mov = {k: list(v) for k, v in asdict(task.target.movable).items() if v is not None}
            head = f"{key}.movable = {mov}: with the target at ({x:g}, {y:g}) m, yaw {math.degrees(yaw):g} deg,"
        else:
            head = f"{key}.position = [{x:g}, {y:g}]: with the target there"
        fault = _placement_fault(task, ws, np.array([x, y, 0.0]), yaw, head)
        if fault is not None:
            return f"{where}: {fault}"
    return None


def _placement_fault(task: Task, ws: Workspace, at: FloatArray, yaw: float, head: str) -> str | None:
    """What is wrong with the camera's goal for the target at `at` [m] turned by `yaw` [rad] (reach, workspace,
    tilt limit, in that order), after `head`, the clause naming that placement; None if nothing."""
    goal = task.goal
    p = goal.aim(at, yaw)
    reach = float(np.linalg.norm(p - np.asarray(SHOULDER)))
    if reach > REACH_M:
        return (
            f"{head} the camera's goal is {reach:.2f} m {_AT_SHOULDER}; it must be within the arm's reach, "
            f"{REACH_M:g} m (move the target or shorten goal.standoff_m)"
        )
    if not ws.contains(p):
        return (
            f"{head} the camera's goal ({', '.join(f'{v:.2f}' for v in p)}) m is {ws.distance(p):.3f} m "
            f"outside the safety workspace ([safety], or the default workspace without one){_outside(ws, p)}; "
            "it must be inside (move the target, change the goal or widen [safety])"
        )
    if ws.tilt is not None:
        view = goal.frame(at, yaw).view
        angle = math.degrees(math.acos(float(np.clip(np.dot(view, ws.tilt.axis), -1.0, 1.0))))
        if angle > ws.tilt.max_deg:
            return (
                f"goal.view = {list(goal.view)}: {head.split(': ', 1)[1]} the camera's axis at the goal "
                f"is {angle:.1f} deg from the safety tilt limit's axis {list(ws.tilt.axis)}; it must be within "
                f"safety.tilt.max_deg = {ws.tilt.max_deg:g} deg (set [safety.tilt] axis to the view, or widen it)"
            )
    return None


def _starts_fault(task: Task, ws: Workspace, where: str) -> str | None:
    """An error line where under 5% of 300 demo starts (drawn as the teacher draws them, seed 0) lie 2 cm inside
    the workspace and within reach; None otherwise."""
    goal = task.goal
    rng = np.random.default_rng(0)
    x, y = task.target.position
    frame = goal.frame(np.array([x, y, 0.0]), math.radians(task.target.yaw_deg))
    look = goal.aim(np.array([x, y, 0.0]), math.radians(task.target.yaw_deg)) + goal.standoff_m * frame.view
    shoulder = np.asarray(SHOULDER)
    inside = 0
    n = 300
    for _ in range(n):
        by_area = task.start.lateral_spread == "area"
        pos, _, _ = draw_start(rng, look, frame, task.start.lateral_m, by_area, task.start.standoff_m)
        inside += ws.distance(pos) < -0.02 and float(np.linalg.norm(pos - shoulder)) <= REACH_M
    if inside >= 0.05 * n:
        return None
    return (
        f"{where}: start.lateral_m = {list(task.start.lateral_m)}, "
        f"start.standoff_m = {list(task.start.standoff_m)}: only {inside} of {n} demo starts drawn from them "
        f"lie 2 cm inside the safety workspace and within the arm's reach, {REACH_M:g} m; at least 5% must "
        "(narrow the ranges or widen [safety])"
    )


def _pose_faults(task: Task, where: str) -> list[str]:
    """An error line for each evaluation pose whose start is out of the arm's reach."""
    goal = task.goal
    shoulder = np.asarray(SHOULDER)
    faults = []
    for set_name, poses in task.poses.items():
        for i, pose in enumerate(poses):
            at = np.array([*(pose.target_xy or task.target.position), 0.0])  # deploy moves the target there
            f = goal.frame(at, math.radians(task.target.yaw_deg))
            o = list(pose.offset)
            p = goal.aim(at, math.radians(task.target.yaw_deg)) + o[0] * f.u + o[1] * f.v + o[2] * f.up
            reach = float(np.linalg.norm(p - shoulder))
            if reach > REACH_M:
                faults.append(
                    f"{where}: poses.{set_name}[{i}].offset = {o}: the start is {reach:.2f} m {_AT_SHOULDER}; it "
                    f"must be within the arm's reach, {REACH_M:g} m"
                )
    return faults


def check_mirror(task: Task, where: str, errors: list[str]) -> None:
    """`goal.mirror`: every geom of the target has its mirror image across the goal's mirror plane (the plane
    through `goal.point` spanned by `goal.view` and `goal.yaw_axis` or `goal.mirror_axis`) in the target: the
    same shape, size and colour at the mirrored centre, turned onto itself (a box's faces along the plane's
    normal or across it, a cylinder's axis in the plane or along its normal). An MJCF target cannot be checked,
    so it is refused."""
    goal = task.goal
    target = task.target
    n = goal.mirror_normal
    assert n is not None
    normal = f"[{', '.join(f'{c:.3g}' for c in n + 0.0)}]"
    head = f"{where}: goal.mirror = true: the target {target.name!r}"
    if target.mjcf is not None:
        errors.append(f"{head} adds MJCF geoms, whose symmetry demotape cannot check; leave goal.mirror out")
        return
    along = np.abs(n)
    axis_aligned = bool(np.isclose(along.max(), 1.0, atol=1e-6))
    for part in target.parts:
        turned_onto_itself = {
            "sphere": True,
            "cylinder": bool(abs(n[2]) < 1e-6 or abs(abs(n[2]) - 1.0) < 1e-6),
            "box": axis_aligned,
        }[part.shape]
        c = np.asarray(part.center)
        mirrored = c - 2.0 * float(np.dot(c - np.asarray(goal.point), n)) * n
        partner = turned_onto_itself and any(
            q.shape == part.shape
            and np.allclose(q.size, part.size, atol=1e-6)
            and np.allclose(q.rgba, part.rgba, atol=1e-6)
            and float(np.linalg.norm(np.asarray(q.center) - mirrored)) < 1e-3
            for q in target.parts
        )
        if not partner:
            at = f"[{', '.join(f'{v:.3g}' for v in mirrored + 0.0)}]"
            errors.append(
                f"{head} is not symmetric across its mirror plane (through goal.point, normal {normal} in the "
                f"target's frame): its {part.shape} {part.name!r} has no mirror image (its centre mirrors to {at} m); "
                "leave goal.mirror out or make the target symmetric"
            )
