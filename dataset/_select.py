"""The slicing arithmetic, as pure functions on arrays: demo clock, demo frames, pairing, --fps, splits.

All stamps are int64 nanoseconds on the session clock; see docs/dataset.md for the semantics.
"""

from __future__ import annotations

import hashlib

import numpy as np
import numpy.typing as npt

from demotape.recorder.demos import demo_at

I64 = npt.NDArray[np.int64]


def demo_clock_offsets(
    starts: list[int], ends: list[int], max_gap_ns: int, removed: list[int] | None = None
) -> list[int]:
    """Demo-clock time [ns] at each input's first frame; inputs must be ordered by start.

    Inside an input the demo clock runs with the session clock, less the stretches its demo edits take out
    (`removed[i]` [ns] in all); between inputs the idle time counts up to `max_gap_ns` (an overlap counts as
    no gap).
    """
    cut = removed or [0] * len(starts)
    offsets = [0]
    for i in range(1, len(starts)):
        gap = min(max(starts[i] - ends[i - 1], 0), max_gap_ns)
        offsets.append(offsets[-1] + (ends[i - 1] - starts[i - 1] - cut[i - 1]) + gap)
    return offsets


def latest_at_or_before(query: I64, stamps: I64) -> I64:
    """Index of the latest stamp <= each query stamp (stamps sorted); -1 where there is none."""
    return np.searchsorted(stamps, query, side="right").astype(np.int64) - 1


def demo_index_from_button(image_stamps: I64, button_stamps: I64, button_on: npt.NDArray[np.bool_]) -> I64:
    """Per image: the index of the demo it belongs to (0, 1, ...), or -1 if the button was off.

    The button state at an image is the latest button message at or before it (off before the first).
    Demo n is the n-th off->on press (the rule is `demotape.recorder.demos`'s).
    """
    return demo_at(image_stamps, button_stamps, button_on)


def demo_index_from_gaps(image_stamps: I64, max_gap_ns: int) -> I64:
    """Per image of a button-less bag: demos are the runs of frames without a gap over `max_gap_ns`."""
    if len(image_stamps) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.cumsum(np.r_[0, np.diff(image_stamps) > max_gap_ns]).astype(np.int64)


def recorded_time_ns(image_stamps: I64, demo: I64, period_ns: int) -> tuple[I64, I64]:
    """Per demo frame: recorded (button-on) time before it, and the time it stands for [ns].

    A frame stands for the time to the next frame of the same demo; the last frame of a demo for one frame
    period. The recorded clock stops between demos.
    """
    if len(image_stamps) == 0:
        return image_stamps.copy(), image_stamps.copy()
    dt = np.diff(image_stamps, append=image_stamps[-1] + period_ns)
    same_next = np.r_[demo[1:] == demo[:-1], False]
    step = np.where(same_next, dt, period_ns).astype(np.int64)
    return np.cumsum(step) - step, step


def fps_keep(recorded_ns: I64, fps: float | None) -> npt.NDArray[np.bool_]:
    """Keeps the first frame at or after each multiple of 1/fps of recorded time (all with fps None)."""
    if fps is None or len(recorded_ns) == 0:
        return np.ones(len(recorded_ns), dtype=bool)
    # 1 us of slack: 30 Hz stamps are whole nanoseconds, so three periods fall 1 ns short of 100 ms.
    slot = np.floor((recorded_ns + 1_000) * (fps / 1e9)).astype(np.int64)
    return np.r_[True, slot[1:] > slot[:-1]]


def pair(image_stamps: I64, stamps: I64, max_age_ns: int) -> I64:
    """Index of the message in force at each image (latest at or before, at most max_age old); else -1."""
    j = latest_at_or_before(image_stamps, stamps)
    ok = j >= 0
    age = np.where(ok, image_stamps - stamps[np.maximum(j, 0)], max_age_ns + 1)
    return np.where(ok & (age <= max_age_ns), j, -1)


def val_demos(
    keys: list[tuple[str, int]], val_fraction: float, seed: int, content: dict[tuple[str, int], str] | None = None
) -> set[tuple[str, int]]:
    """The demos held out for validation: whole demos, chosen by a seeded hash so the choice is stable.

    `content` maps a demo's key to what the demo is (the slicer passes its start offset in the session and
    its frame count): the hash then ranks demos by content, not by the session's random id, so the same
    recording made twice from the same seed gets the same split. At least one demo goes to validation
    when val_fraction > 0 and there are two or more demos.
    """
    if val_fraction <= 0 or len(keys) < 2:
        return set()
    content = content or {}

    def rank(k: tuple[str, int]) -> str:
        what = content.get(k, f"{k[0]}:{k[1]}")
        return hashlib.sha256(f"{seed}:{what}".encode()).hexdigest()

    ranked = sorted(keys, key=lambda k: (rank(k), k))
    n = min(len(keys) - 1, max(1, round(val_fraction * len(keys))))
    return set(ranked[:n])
