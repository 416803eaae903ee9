"""Small task specs built in code from the cup's (the other built-in tasks are not needed): one whose goal fixes
the yaw about the optical axis, one seen from the side with boxes, spheres and cylinders, and the session
metadata keys that carry a task."""

from __future__ import annotations

import json
from typing import Any

from demotape.robot.task import Task, load_task, task_from_dict


def cup_dict() -> dict[str, Any]:
    return load_task("cup").to_dict()


def yaw_task(name: str = "mugtest") -> Task:
    """The cup's scene with a goal that fixes the camera's x axis (yaw matters)."""
    d = cup_dict()
    return task_from_dict(d | {"name": name, "goal": d["goal"] | {"yaw_axis": [1.0, 0.0, 0.0]}, "source": "test"})


def _obj(name: str, shape: str, size: list[float], position: list[float], part: dict[str, Any]) -> dict[str, Any]:
    return {
        "name": name,
        "shape": shape,
        "size": size,
        "rgba": [0.5, 0.4, 0.3, 1.0],
        "position": position,
        "part": [part],
    }


def side_task() -> Task:
    """A shelf (a box turned 30 degrees) looked at from the side, with a sphere marker on it, a ball and a can."""
    marker = {"name": "marker", "shape": "sphere", "size": [0.02], "center": [-0.05, 0.0, 0.2], "rgba": [0, 1, 0, 1]}
    shelf = _obj("shelf", "box", [0.1, 0.3, 0.3], [0.55, 0.0], marker) | {"yaw_deg": 30.0}
    dot = {"name": "dot", "shape": "box", "size": [0.01, 0.01, 0.01], "center": [0, 0, 0.06], "rgba": [1, 1, 1, 1]}
    lid = {"name": "lid", "shape": "cylinder", "size": [0.028, 0.004], "center": [0, 0, 0.122], "rgba": [0, 0, 0, 1]}
    goal = {
        "target": "shelf",
        "point": [-0.05, 0.0, 0.2],
        "view": [1.0, 0.0, 0.0],
        "standoff_m": 0.2,
        "min_standoff_m": 0.12,
        "max_standoff_m": 0.3,
        "max_offset_m": 0.03,
        "max_tilt_deg": 10.0,
        "yaw_axis": [0.0, -1.0, 0.0],
        "max_yaw_deg": 15.0,
        "hold_s": 0.4,
        "time_limit_s": 60.0,
    }
    objects = [
        shelf,
        _obj("ball", "sphere", [0.03], [0.4, 0.25], dot),
        _obj("can", "cylinder", [0.03, 0.12], [0.35, -0.25], lid),
    ]
    return task_from_dict(
        cup_dict() | {"name": "sidetest", "scene": {"object": objects}, "goal": goal, "source": "test"}
    )


def session_keys(task: Task) -> dict[str, str]:
    """The `demotape.session` metadata keys that carry a task (docs/format.md)."""
    return {"task": task.name, "task_spec": json.dumps(task.to_dict()), "task_digest": task.digest()}
