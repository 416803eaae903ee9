"""Small task specs built in code from the cup's (the other built-in tasks are not needed): one whose goal fixes
the yaw about the optical axis, one seen from the side with boxes, spheres and cylinders, and the session
metadata keys that carry a task."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from demotape.robot.task.load import Task, load_task, task_from_dict


def cup_dict() -> dict[str, Any]:
    return load_task("cup").to_dict()


def yaw_task(name: str = "mugtest", mirror: bool = False) -> Task:
    """The cup's scene with a goal that fixes the camera's x axis (yaw matters); `mirror`: and says the cup and
    its goal are symmetric across the plane of that axis and the view (they are)."""
    d = cup_dict()
    goal = d["goal"] | {"yaw_axis": [1.0, 0.0, 0.0]} | ({"mirror": True} if mirror else {})
    return task_from_dict(d | {"name": name, "goal": goal, "source": "test"})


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
    side = {"name": "sidetest", "scene": {"object": objects}, "goal": goal, "source": "test"}
    # A side view needs a workspace whose tilt limit is about the view, not straight down: the shelf's.
    return task_from_dict(cup_dict() | side | {"safety": load_task("shelf").to_dict()["safety"]})


def session_keys(task: Task) -> dict[str, str]:
    """The `demotape.session` metadata keys that carry a task (docs/format.md)."""
    return {"task": task.name, "task_spec": json.dumps(task.to_dict()), "task_digest": task.digest()}


def write_task_session(path: Path, task: Task, frames: int = 12, target_yaw_deg: float = 0.0) -> Path:
    """A small demotape session of `task` (its metadata keys): 30 Hz camera frames, the flange closing in on the
    goal, the target's pose on /world/cup_pose (turned by `target_yaw_deg`), one demo."""
    import cv2
    import numpy as np
    from mcap.writer import Writer

    from demotape.recorder import ros2
    from demotape.robot import Pose, Twist

    x, y = task.target.position
    yaw = float(np.radians(target_yaw_deg))
    target = Pose(x, y, 0.0, 0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
    aim = task.goal.aim(np.array([x, y, 0.0]), yaw)
    jpeg = cv2.imencode(".jpg", np.full((32, 32, 3), 90, np.uint8))[1].tobytes()
    topics = {
        "/camera/image/compressed": "sensor_msgs/msg/CompressedImage",
        "/teleop/twist": "geometry_msgs/msg/TwistStamped",
        "/robot/ee_pose": "geometry_msgs/msg/PoseStamped",
        "/world/cup_pose": "geometry_msgs/msg/PoseStamped",
        "/teleop/recording": "std_msgs/msg/Bool",
    }
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        meta = {"session_id": path.stem.ljust(32, "0")[:32], "format_version": "1", "kind": "deploy"}
        w.add_metadata("demotape.session", meta | session_keys(task))
        ids = {
            t: w.register_channel(t, "cdr", w.register_schema(m, "ros2msg", ros2.schema_text(m)))
            for t, m in topics.items()
        }
        for k in range(frames):
            s = 10**12 + k * round(1e9 / 30)
            p = aim + (frames - 1 - k) * np.array([0.01, 0.005, 0.0])
            w.add_message(ids["/camera/image/compressed"], s, ros2.compressed_image(s, "cam", jpeg), s)
            w.add_message(ids["/teleop/twist"], s, ros2.twist_stamped(s, "tool0", Twist(-0.3, -0.15)), s)
            w.add_message(ids["/robot/ee_pose"], s, ros2.pose_stamped(s, "base", Pose(*p, 0.0, 1.0, 0.0, 0.0)), s)
            if k == 0:
                w.add_message(ids["/world/cup_pose"], s, ros2.pose_stamped(s, "base", target), s)
                w.add_message(ids["/teleop/recording"], s, ros2.bool_msg(True), s)
        w.finish()
    return path


def refused(text: str, tmp_path: Path) -> tuple[Path, list[str]]:
    """A spec's text written to tmp_path/spec.toml and loaded: (the file, the lines its TaskError holds).

    Raises:
        AssertionError: the spec loaded.
    """
    from demotape.robot.task.load import TaskError

    path = tmp_path / "spec.toml"
    path.write_text(text)
    try:
        load_task(path)
    except TaskError as err:
        return path, err.lines
    raise AssertionError(f"{path} loaded; it was to be refused")


def tasks_check(text: str, tmp_path: Path) -> tuple[Path, int]:
    """A spec's text written to tmp_path/spec.toml and checked by `demotape tasks check`: (the file, exit code)."""
    from demotape.cli import main

    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path, main(["tasks", "check", str(path)])


def view_stage(
    name: str, standoff_m: float, min_m: float, max_m: float, hold_s: float = 0.2, time_limit_s: float | None = None
) -> str:
    """A `[[stage]]` table (TOML text) of kind view: the camera looking straight down at the cube's top centre
    (stack.toml's cube, 4 cm tall) from `standoff_m`, within [`min_m`, `max_m`]."""
    limit = "" if time_limit_s is None else f"time_limit_s = {time_limit_s}\n"
    return (
        f'\n[[stage]]\nname = "{name}"\nkind = "view"\ntarget = "cube"\npoint = [0.0, 0.0, 0.04]\n'
        f"view = [0.0, 0.0, -1.0]\nstandoff_m = {standoff_m}\nmin_standoff_m = {min_m}\nmax_standoff_m = {max_m}\n"
        f"hold_s = {hold_s}\n{limit}"
    )
