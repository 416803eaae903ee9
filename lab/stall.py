"""The stall rule of a sim trial: a camera that has stood still away from the goal for a while will not reach it.

In the sim the scene is static and the policy a function of the image, so an arm at rest away from the goal
sees the same view tick after tick (up to the camera's noise) and keeps commanding what holds it there: a
runaway pinned against the safety workspace, or an arm settled off the goal. Such a trial would run to its
timeout (60 s of session clock for the built-in tasks) and fail; the rule ends it once the camera has moved
less than `STALL_M` and turned less than `STALL_DEG` over the last `stall_s` seconds, as a failure marked
`stalled_s`. A deployment's report counts them, so a rule that ended a trial which could still have succeeded
would show as a changed success count against `deploy --stall none` (docs/lab.md).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from demotape.robot import Pose

STALL_M = 0.002  # the camera's largest distance from where it is now, over the window [m]
STALL_DEG = 1.0  # and its largest turn from how it is now [deg]


class StallWatch:
    """Says when the camera has stood still for the last `ticks` ticks (within `STALL_M` and `STALL_DEG`)."""

    def __init__(self, ticks: int, max_m: float = STALL_M, max_deg: float = STALL_DEG) -> None:
        if ticks < 2:
            raise ValueError(f"StallWatch needs a window of >= 2 ticks, got {ticks}")
        self._positions: deque[np.ndarray] = deque(maxlen=ticks)
        self._quats: deque[np.ndarray] = deque(maxlen=ticks)
        self._max_m = max_m
        # Two unit quaternions q, p are within angle a of each other when |q . p| >= cos(a / 2).
        self._min_dot = math.cos(math.radians(max_deg) / 2)

    def clear(self) -> None:
        """Forget the window (the camera is at the goal: a stall is judged away from it only)."""
        self._positions.clear()
        self._quats.clear()

    def still(self, pose: Pose) -> bool:
        """Adds this tick's camera pose; True once the whole window lies within the limits of it."""
        now_p = np.array(pose[:3], dtype=np.float64)
        now_q = np.array(pose[3:], dtype=np.float64)
        self._positions.append(now_p)
        self._quats.append(now_q)
        if len(self._positions) < (self._positions.maxlen or 0):
            return False
        moved = np.linalg.norm(np.asarray(self._positions) - now_p, axis=1).max()
        turned = np.abs(np.asarray(self._quats) @ now_q).min()
        return bool(moved < self._max_m and turned >= self._min_dot)
