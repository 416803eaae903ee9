"""Live camera warnings while a person records: the rate falls below the configured one, or frames freeze.

A `CameraMonitor` is a tick observer (it runs on the writer thread after each tick, as the live view does):
it keeps the frame stamps of the last `rate_window_s` and the stretch of frames with the same JPEG bytes,
and calls `warn(line)` when the rate over that window drops below `min_rate_fraction` of the configured rate
or the frames stay identical for `frozen_s` while the flange moves `frozen_motion_m` (a robot at rest sees an
unchanged view), and once more when the camera is back. The thresholds are `check`'s (`CheckConfig`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from .config import CheckConfig
from .tick import Tick


class CameraMonitor:
    """Warns within a second of a camera rate drop or a freeze.

    Args:
        rate_hz: the configured camera rate [Hz].
        warn: receives one line per warning (the terminal, the live view).
        config: the thresholds.
    """

    def __init__(self, rate_hz: float, warn: Callable[[str], None], config: CheckConfig | None = None) -> None:
        self.config = config or CheckConfig()
        self.rate_hz = rate_hz
        self.warn = warn
        self.warnings: list[tuple[int, str]] = []  # (tick stamp [ns], line), for tests and summaries
        self._frames: deque[int] = deque()
        self._first: int | None = None
        self._same_since: int | None = None
        self._same_path = 0.0
        self._last_jpeg: bytes | None = None
        self._last_pos: np.ndarray | None = None
        self._slow = self._frozen = False

    def _say(self, stamp: int, line: str) -> None:
        self.warnings.append((stamp, line))
        self.warn(line)

    def __call__(self, tick: Tick, jpeg: bytes | None) -> None:
        now = tick.stamp
        self._first = now if self._first is None else self._first
        window = round(self.config.rate_window_s * 1e9)
        pos = np.asarray(tick.pose.position, dtype=np.float64)
        moved = 0.0 if self._last_pos is None else float(np.linalg.norm(pos - self._last_pos))
        self._last_pos = pos
        if jpeg is not None:
            self._frames.append(tick.image_stamp if tick.image_stamp is not None else now)
            if jpeg == self._last_jpeg and self._same_since is not None:
                self._same_path += moved
            else:
                self._same_since, self._same_path = self._frames[-1], 0.0
            self._last_jpeg = jpeg
        else:
            self._same_path += moved
        while self._frames and self._frames[0] <= now - window:
            self._frames.popleft()
        self._check_rate(now, window)
        self._check_frozen(now)

    def _check_rate(self, now: int, window: int) -> None:
        if self._first is None or now - self._first < window:
            return
        rate = len(self._frames) / self.config.rate_window_s
        slow = rate < self.config.min_rate_fraction * self.rate_hz
        if slow and not self._slow:
            self._say(now, f"camera at {rate:.0f} Hz, below the configured {self.rate_hz:.0f} Hz")
        elif self._slow and not slow:
            self._say(now, f"camera back at {rate:.0f} Hz")
        self._slow = slow

    def _check_frozen(self, now: int) -> None:
        since = self._same_since
        frozen = (
            since is not None
            and (now - since) / 1e9 > self.config.frozen_s
            and self._same_path >= self.config.frozen_motion_m
        )
        if frozen and not self._frozen:
            held = (now - since) / 1e9 if since is not None else 0.0
            self._say(now, f"camera frozen: the same frame for {held:.1f} s while the arm moves")
        elif self._frozen and not frozen:
            self._say(now, "camera frames change again")
        self._frozen = frozen


def chain(*observers: Callable[[Tick, bytes | None], None] | None) -> Callable[[Tick, bytes | None], None] | None:
    """One tick observer calling each given one in turn (None when none is given)."""
    present = [o for o in observers if o is not None]
    if not present:
        return None
    if len(present) == 1:
        return present[0]

    def call(tick: Tick, jpeg: bytes | None) -> None:
        for observer in present:
            observer(tick, jpeg)

    return call
