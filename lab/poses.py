"""Deployment start poses: the paper-like default set, the held-out set, and pose files.

Each pose is the flange's offset from the goal above the cup [m] (base frame), its tilt about x and y and its
yaw [deg]; a pose may also place the cup (`cup_xy` [m]; the training-distribution starts of DAgger do).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from .errors import LabError

# The paper's protocol: the cup fixed, 9 start poses, 5 close to the cup and 4 further away. Each pose is the
# flange's offset from the goal above the cup [m] (base frame), its tilt about x and y and yaw [deg].
DEFAULT_POSES: tuple[dict[str, Any], ...] = (
    {"name": "close-1", "offset": [0.06, 0.0, 0.03], "tilt": [0, 8], "yaw": 0},
    {"name": "close-2", "offset": [-0.05, 0.05, 0.0], "tilt": [-6, 0], "yaw": 20},
    {"name": "close-3", "offset": [0.0, -0.07, 0.05], "tilt": [8, 0], "yaw": -25},
    {"name": "close-4", "offset": [0.05, 0.06, -0.04], "tilt": [5, -5], "yaw": 40},
    {"name": "close-5", "offset": [-0.07, -0.03, 0.06], "tilt": [0, -8], "yaw": -40},
    {"name": "far-1", "offset": [0.18, 0.1, 0.12], "tilt": [-10, 15], "yaw": 60},
    {"name": "far-2", "offset": [-0.15, 0.15, 0.08], "tilt": [-15, -10], "yaw": -60},
    {"name": "far-3", "offset": [0.15, -0.16, 0.15], "tilt": [15, 10], "yaw": 80},
    {"name": "far-4", "offset": [-0.2, -0.08, -0.05], "tilt": [5, -18], "yaw": -80},
)


# A second set of the same spread (5 close, 4 further; other offsets, tilts and yaws), kept aside: no recipe
# setting is chosen by its results here, so it tells whether a result holds off the poses it was tuned on.
HOLDOUT_POSES: tuple[dict[str, Any], ...] = (
    {"name": "hold-close-1", "offset": [-0.04, -0.06, 0.04], "tilt": [7, 4], "yaw": 30},
    {"name": "hold-close-2", "offset": [0.07, 0.03, -0.03], "tilt": [-4, 7], "yaw": -15},
    {"name": "hold-close-3", "offset": [0.02, 0.07, 0.06], "tilt": [-8, -3], "yaw": 55},
    {"name": "hold-close-4", "offset": [-0.06, 0.02, -0.05], "tilt": [3, -7], "yaw": -50},
    {"name": "hold-close-5", "offset": [0.04, -0.05, 0.01], "tilt": [-5, -6], "yaw": 10},
    {"name": "hold-far-1", "offset": [-0.12, 0.17, 0.1], "tilt": [-12, -12], "yaw": -70},
    {"name": "hold-far-2", "offset": [0.2, 0.05, -0.04], "tilt": [-6, 17], "yaw": 45},
    {"name": "hold-far-3", "offset": [0.05, -0.2, 0.13], "tilt": [16, -5], "yaw": -35},
    {"name": "hold-far-4", "offset": [-0.17, -0.12, 0.05], "tilt": [12, -14], "yaw": 75},
)
POSE_SETS = {"default": DEFAULT_POSES, "holdout": HOLDOUT_POSES}


def load_poses(path: str | Path | None) -> list[dict[str, Any]]:
    """The start poses: a named set ("default", "holdout"; None is "default"), or a TOML (`[[pose]]`
    tables) / JSON (a list) file of them."""
    if path is None:
        return [dict(p) for p in DEFAULT_POSES]
    if str(path) in POSE_SETS:
        return [dict(p) for p in POSE_SETS[str(path)]]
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
    poses = []
    for i, p in enumerate(raw):
        try:
            offset = [float(v) for v in p["offset"]]
            tilt = [float(v) for v in p.get("tilt", [0.0, 0.0])]
        except (KeyError, TypeError, ValueError):
            raise LabError(f"{path}: pose {i} needs offset = [x, y, z] (and optional tilt = [x, y], yaw)") from None
        if len(offset) != 3 or len(tilt) != 2:
            raise LabError(f"{path}: pose {i}: offset has 3 numbers, tilt 2")
        pose = {
            "name": str(p.get("name", f"pose-{i + 1}")),
            "offset": offset,
            "tilt": tilt,
            "yaw": float(p.get("yaw", 0.0)),
        }
        if "cup_xy" in p:
            try:
                pose["cup_xy"] = [float(v) for v in p["cup_xy"]][:2]
            except (TypeError, ValueError):
                raise LabError(f"{path}: pose {i}: cup_xy = [x, y] [m]") from None
        poses.append(pose)
    return poses
