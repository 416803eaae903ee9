"""Drawing a concrete `Scene` from a task's `VariationSpec`, and where a distractor may stand.

A distractor stands on the table, clear of every scene object and of the other distractors, and outside the
goal's view of the target: no part of it comes within a margin of the lines from the goal camera to the goal
point and to the rim of the target's top (`blocks_view`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .scene import (
    CameraFx,
    Distractor,
    DistractorRange,
    Light,
    RgbRange,
    Scene,
    Surface,
    SurfaceRange,
    VariationSpec,
)
from .spec import Task

TABLE_X, TABLE_Y = (-0.7, 1.3), (-1.0, 1.0)  # the sim table's top [m] (robot/sim/_mjcf.py)
_MARGIN_M = 0.02  # clearance of a distractor from the view lines, the objects and each other [m]
_TRIES = 50  # placements tried per distractor before it is left out


def _rgb(rng: np.random.Generator, ranges: RgbRange) -> tuple[float, float, float]:
    r, g, b = (float(rng.uniform(lo, hi)) for lo, hi in ranges)
    return (r, g, b)


def _surface(rng: np.random.Generator, spec: SurfaceRange | None) -> Surface | None:
    if spec is None:
        return None
    return Surface(str(spec.textures[int(rng.integers(len(spec.textures)))]), _rgb(rng, spec.rgb))


def footprint(obj: Any) -> float:
    """An object's radius on the table [m]: the largest extent of its geoms from its centre, in x and y."""
    reach = 0.0
    for part in obj.parts:
        half = {"box": math.hypot(part.size[0], part.size[1]) / 2}.get(part.shape, part.size[0])
        reach = max(reach, math.hypot(part.center[0], part.center[1]) + half)
    return reach


def view_lines(task: Task, target_xy: np.ndarray, target_yaw: float, scale: float = 1.0) -> list[np.ndarray]:
    """Points along the goal camera's lines of sight to the goal point and to the target's top rim [m]."""
    goal = task.goal
    position = np.array([target_xy[0], target_xy[1], 0.0])
    eye = goal.aim(position, target_yaw) + 0.031 * goal.frame(position, target_yaw).view  # the camera's lens
    point = eye + (goal.standoff_m - 0.031) * goal.frame(position, target_yaw).view
    radius = footprint(task.target) * scale
    ends = [point] + [
        point + radius * np.array([math.cos(a), math.sin(a), 0.0])
        for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)
    ]
    s = np.linspace(0.0, 1.0, 25)[:, None]
    return [eye + s * (end - eye) for end in ends]


def blocks_view(d: Distractor, target_xy: np.ndarray, lines: list[np.ndarray], margin: float = _MARGIN_M) -> bool:
    """Whether a distractor (as its vertical cylinder) comes within `margin` of any view line."""
    radius, height = d.footprint()
    centre = np.asarray(target_xy[:2]) + np.asarray(d.offset)
    for pts in lines:
        near = np.hypot(pts[:, 0] - centre[0], pts[:, 1] - centre[1]) < radius + margin
        if bool(np.any(near & (pts[:, 2] < height + margin))):
            return True
    return False


def _distractor(rng: np.random.Generator, spec: DistractorRange) -> Distractor:
    shape = str(spec.shapes[int(rng.integers(len(spec.shapes)))])
    half, height = float(rng.uniform(*spec.size_m)), float(rng.uniform(*spec.height_m))
    if shape == "box":
        size: tuple[float, ...] = (2 * half, 2 * half * float(rng.uniform(0.6, 1.0)), height)
    elif shape == "cylinder":
        size = (half, height)
    else:
        size = (half,)
    r, phi = float(rng.uniform(*spec.distance_m)), float(rng.uniform(-math.pi, math.pi))
    yaw = float(rng.uniform(-180.0, 180.0))
    return Distractor(shape, size, (r * math.cos(phi), r * math.sin(phi)), yaw, _rgb(rng, spec.rgb))


def place_ok(
    d: Distractor, task: Task, target_xy: np.ndarray, others: list[tuple[np.ndarray, float]], lines: list[np.ndarray]
) -> bool:
    """On the table, clear of `others` ((centre, radius) on the table) and of the goal's view lines."""
    centre = np.asarray(target_xy[:2]) + np.asarray(d.offset)
    radius = d.footprint()[0]
    if not (
        TABLE_X[0] + radius <= centre[0] <= TABLE_X[1] - radius
        and TABLE_Y[0] + radius <= centre[1] <= TABLE_Y[1] - radius
    ):
        return False
    if any(float(np.linalg.norm(centre - c)) < radius + r + _MARGIN_M for c, r in others):
        return False
    return not blocks_view(d, target_xy, lines)


def object_footprints(task: Task, positions: dict[str, np.ndarray]) -> list[tuple[np.ndarray, float]]:
    """The scene objects other than the target as (centre on the table [m], radius [m])."""
    return [(np.asarray(positions[o.name][:2]), footprint(o)) for o in task.objects if o.name != task.goal.target]


def draw_scene(
    spec: VariationSpec,
    rng: np.random.Generator,
    task: Task,
    target: tuple[np.ndarray, float],
    others: list[tuple[np.ndarray, float]],
) -> Scene:
    """A scene drawn from `spec` around the target where it stands now.

    Args:
        spec: the task's variation ranges.
        rng: the teacher's scene stream (its own, so variation leaves the teacher's other draws as they were).
        task: the task (its goal and target).
        target: the target's position on the table [m] and its turn [rad].
        others: the other scene objects (`object_footprints`), which distractors keep clear of.
    """
    light = Light()
    if spec.light is not None:
        light = Light(
            float(rng.uniform(*spec.light.scale)),
            float(rng.uniform(0.0, spec.light.max_tilt_deg)),
            float(rng.uniform(-180.0, 180.0)),
            float(rng.uniform(*spec.light.temperature_k)),
        )
    table, floor = _surface(rng, spec.table), _surface(rng, spec.floor)
    target_rgb, scale = None, 1.0
    if spec.target is not None:
        target_rgb = _rgb(rng, spec.target.rgb) if spec.target.rgb is not None else None
        scale = float(rng.uniform(*spec.target.scale))
    distractors: list[Distractor] = []
    if spec.distractors is not None:
        target_xy, target_yaw = np.asarray(target[0][:2]), float(target[1])
        lines = view_lines(task, target_xy, target_yaw, scale)
        taken = [(target_xy, footprint(task.target) * scale), *others]
        lo, hi = spec.distractors.count
        for _ in range(int(rng.integers(lo, hi + 1))):
            for _ in range(_TRIES):
                d = _distractor(rng, spec.distractors)
                if place_ok(d, task, target_xy, taken, lines):
                    distractors.append(d)
                    taken.append((np.asarray(target_xy[:2]) + np.asarray(d.offset), d.footprint()[0]))
                    break
    camera = CameraFx()
    if spec.camera is not None:
        c = spec.camera
        quality = None if c.jpeg_quality is None else int(rng.integers(c.jpeg_quality[0], c.jpeg_quality[1] + 1))
        camera = CameraFx(
            float(rng.uniform(*c.exposure)),
            (float(rng.uniform(*c.white_balance)), 1.0, float(rng.uniform(*c.white_balance))),
            float(rng.uniform(*c.noise_sigma)),
            float(rng.uniform(*c.blur_sigma_px)),
            quality,
        )
    return Scene(light, table, floor, target_rgb, scale, tuple(distractors), camera, int(rng.integers(2**31)))
