"""Demos from the record button: the one rule that tells demo time from idle time in a session.

The button topic (/teleop/recording, std_msgs/Bool) is published on every change and re-published at 1 Hz, so
repeated values are the norm. Each message's state holds until the next message (the last one's until the end
of the file, or for ever where no end is given); demo n is the n-th off->on change, counting a first message
that is on as a change, so a re-published "on" continues a demo and never starts one.

Stamps are sorted (the caller's order settles ties) nanoseconds on the session clock; int64 or uint64 (an
MCAP log time may not fit int64), kept in the dtype given.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

I64 = npt.NDArray[np.int64]
Stamps = npt.NDArray[np.integer[Any]]
Bools = npt.NDArray[np.bool_]


def _presses(on: Bools) -> Bools:
    """Per message: whether it starts a demo (on, after an off or as the first message)."""
    return on & ~np.r_[False, on[:-1]]


def demo_of_messages(on: npt.ArrayLike) -> I64:
    """Per button message: the demo it is part of (0, 1, ...), or -1 where the button is off.

    Args:
        on: the button state of each message, in stamp order.
    """
    v = np.asarray(on, dtype=bool)
    return np.where(v, np.cumsum(_presses(v)) - 1, -1).astype(np.int64)


def demo_at(query: npt.ArrayLike, stamps: npt.ArrayLike, on: npt.ArrayLike) -> I64:
    """Per query stamp: the demo of the latest button message at or before it, or -1 while the button is off
    (and before the first message).

    Args:
        query: stamps to classify [ns], e.g. camera frames.
        stamps: the button messages' stamps [ns], sorted.
        on: their states.
    """
    q = np.asarray(query)
    j = np.searchsorted(np.asarray(stamps), q, side="right").astype(np.int64) - 1
    demo = demo_of_messages(on)
    out = np.full(len(q), -1, dtype=np.int64)
    ok = j >= 0
    out[ok] = demo[j[ok]]
    return out


def demo_intervals(stamps: npt.ArrayLike, on: npt.ArrayLike, end_ns: int) -> tuple[Stamps, Stamps]:
    """The [start, end) of each demo [ns]: from its press to the next off message; a demo still on at the last
    message lasts until `end_ns` (or the last stamp, if later).

    Args:
        stamps: the button messages' stamps [ns], sorted.
        on: their states.
        end_ns: the end of the file [ns].

    Returns:
        (starts, ends), one entry per demo, in the dtype of `stamps`.
    """
    t = np.asarray(stamps)
    v = np.asarray(on, dtype=bool)
    if len(t) == 0:
        return t.copy(), t.copy()
    starts = t[_presses(v)]
    # The first off message after a run of on ones ends that demo.
    ends = t[~v & np.r_[False, v[:-1]]]
    if len(ends) < len(starts):
        ends = np.r_[ends, np.array([max(end_ns, int(t[-1]))], dtype=t.dtype)]
    return starts, ends
