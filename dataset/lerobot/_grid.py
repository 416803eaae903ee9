"""The frame grid of a LeRobot export: which recorded frames stand on `timestamp == frame_index / fps`.

LeRobot needs every episode sampled on a uniform grid at an integer rate. A demo's recorded frames are not
always on one (after `slice --fps 15.5` they are 1 or 2 camera ticks apart), so the export picks the grid and
the frames on it, and never invents or repeats a frame:

- the grid of a demo starts at its first frame: slot k at `t0 + k / fps`;
- slot k owns the frames captured in `[t0 + (k - 1/2) / fps, t0 + (k + 1/2) / fps)` (1 us of slack: a frame
  halfway goes to the later slot, also when its stamp was rounded down to the nanosecond) and keeps the one
  nearest its time (the earlier on a tie); the other frames of the slot are left out;
- a rate fits when every slot from the first to the last frame of every demo owns a frame; the default rate
  is the highest that fits (trying downwards from the frames' median rate), and an asked-for rate that does
  not fit is refused.

A kept frame's capture time differs from its grid time by less than half a period; the export reports the
largest difference and how many frames it left out. All stamps are int64 nanoseconds.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..errors import DatasetError

I64 = npt.NDArray[np.int64]
_SECOND = 1_000_000_000
DEFAULT_FPS = 30  # the camera rate of demotape sessions, for demos too short to measure one
# A frame halfway between two slots goes to the later one. 1 us of slack makes that hold for stamps rounded to
# whole nanoseconds (tick 13 of a 30 Hz camera falls 0.3 ns short of 6.5 periods of 15 Hz), as in `--fps`.
_SLACK_NS = 1_000


class Grid(NamedTuple):
    """The frames of one demo on the grid.

    Attributes:
        keep: index into the demo's frames of the frame in each slot, in slot order.
        offset_ns: capture time minus grid time of each kept frame [ns].
    """

    keep: I64
    offset_ns: I64


def slots(stamps: I64, fps: int) -> I64:
    """The slot of each frame of one demo (stamps sorted, [ns]): round((t - t0) * fps / 1 s), halves up."""
    rel = stamps - stamps[0] + _SLACK_NS
    return (2 * rel * fps + _SECOND) // (2 * _SECOND)


def on_grid(stamps: I64, fps: int) -> Grid:
    """The frame each slot keeps (the nearest to its time, the earlier on a tie) and their offsets."""
    slot = slots(stamps, fps)
    grid_ns = (slot * _SECOND + fps // 2) // fps  # slot time, rounded to the nanosecond
    offset = (stamps - stamps[0]) - grid_ns
    order = np.lexsort((stamps, np.abs(offset), slot))
    first = np.r_[True, slot[order][1:] != slot[order][:-1]]
    keep = order[first]
    return Grid(keep.astype(np.int64), offset[keep].astype(np.int64))


def empty_slots(stamps: I64, fps: int) -> int:
    """How many slots between a demo's first and last frame own no frame at this rate."""
    if len(stamps) == 0:
        return 0
    slot = slots(stamps, fps)
    return int(slot[-1] + 1 - len(np.unique(slot)))


def median_fps(demos: list[I64]) -> float:
    """The frames' median rate [Hz] over the gaps inside demos (DEFAULT_FPS when no demo has two frames)."""
    gaps = np.concatenate([np.diff(d) for d in demos if len(d) > 1] or [np.zeros(0, np.int64)])
    gaps = gaps[gaps > 0]
    return _SECOND / float(np.median(gaps)) if len(gaps) else float(DEFAULT_FPS)


def choose_fps(demos: list[I64], fps: int | None) -> int:
    """The export's rate [Hz]: `fps` if every demo fits it, else the highest rate that fits all.

    Raises:
        DatasetError: `fps` leaves slots empty (the message names the highest rate that fits), or no rate
            of 1 Hz or more fits.
    """
    highest = None
    for rate in range(max(1, math.ceil(median_fps(demos) - 1e-9)), 0, -1):
        if all(empty_slots(d, rate) == 0 for d in demos):
            highest = rate
            break
    if fps is not None:
        bad = [k for k, d in enumerate(demos) if empty_slots(d, fps)]
        if bad:
            fits = f"the highest rate that fits is {highest} Hz" if highest else "no rate of 1 Hz or more fits"
            raise DatasetError(
                f"--fps {fps}: {len(bad)} demo(s) have grid slots without a recorded frame (demo "
                f"{', '.join(map(str, bad[:5]))}{', ...' if len(bad) > 5 else ''}); frames are never invented: "
                f"{fits}"
            )
        return fps
    if highest is None:
        raise DatasetError("no integer frame rate of 1 Hz or more fits every demo (a gap of over a second)")
    return highest
