"""Deployment start poses: a task's named sets (the default and the held-out one) and pose files.

Each pose is the flange's offset from the task's goal [m] in the goal frame (x, y across the view, z back
along it: for the cup, the base frame), its tilt about the goal's x and y and its yaw about the optical axis
[deg]; a pose may also place the target (`cup_xy` [m]; the training-distribution starts of DAgger do).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from demotape.robot.task.load import load_task
from demotape.robot.task.spec import DEFAULT_TASK, StartPose, Task

from .errors import LabError

# The cup task's sets (robot/task/builtin/cup.toml owns them): the paper's protocol, the cup fixed, 9 start poses, 5
# close to the cup and 4 further away; and a second set of the same spread kept aside, so a result can be
# checked off the poses it was tuned on.
_PAPER_TASK = load_task(DEFAULT_TASK)
DEFAULT_POSES: tuple[StartPose, ...] = _PAPER_TASK.poses["default"]
HOLDOUT_POSES: tuple[StartPose, ...] = _PAPER_TASK.poses["holdout"]
POSE_SETS = {"default": DEFAULT_POSES, "holdout": HOLDOUT_POSES}


def load_poses(path: str | Path | None, task: Task | None = None) -> list[StartPose]:
    """The start poses: one of the task's named sets ("default", "holdout", ...; None is "default"; the task
    defaults to the cup), or a TOML (`[[pose]]` tables) / JSON (a list) file of them."""
    task = task or load_task()
    if path is None or str(path) in task.poses:
        return task.pose_set("default" if path is None else str(path))
    if str(path) in POSE_SETS and "/" not in str(path):
        raise LabError(f"task {task.name} has no pose set {str(path)!r}; it has {', '.join(sorted(task.poses))}")
    path = Path(path)
    try:
        text = path.read_text()
        raw = json.loads(text) if path.suffix == ".json" else tomllib.loads(text).get("pose")
    except FileNotFoundError:
        raise LabError(f"no such pose file: {path}") from None
    except (ValueError, tomllib.TOMLDecodeError) as err:
        raise LabError(f"{path} is not a valid pose file: {err}") from None
    if not isinstance(raw, list) or not raw:
        raise LabError(f"{path}: expected a non-empty list of poses ([[pose]] in TOML)")
    return [_file_pose(path, i, p) for i, p in enumerate(raw)]


def _file_pose(path: Path, i: int, p: Any) -> StartPose:
    """Pose `i` of a pose file, `p` as the file holds it."""
    try:
        offset = tuple(float(v) for v in p["offset"])
        tilt = tuple(float(v) for v in p.get("tilt", [0.0, 0.0]))
    except (KeyError, TypeError, ValueError):
        raise LabError(f"{path}: pose {i} needs offset = [x, y, z] (and optional tilt = [x, y], yaw)") from None
    if len(offset) != 3 or len(tilt) != 2:
        raise LabError(f"{path}: pose {i}: offset has 3 numbers, tilt 2")
    name, yaw = str(p.get("name", f"pose-{i + 1}")), float(p.get("yaw", 0.0))
    target_xy = None
    if "cup_xy" in p:
        try:
            target_xy = tuple(float(v) for v in p["cup_xy"])[:2]
        except (TypeError, ValueError):
            raise LabError(f"{path}: pose {i}: cup_xy = [x, y] [m]") from None
    return StartPose(name=name, offset=offset, tilt=tilt, yaw=yaw, target_xy=target_xy)
