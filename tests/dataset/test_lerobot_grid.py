"""The LeRobot export's frame grid: which recorded frames stand on `timestamp == frame_index / fps`."""

from __future__ import annotations

import numpy as np
import pytest

from demotape.dataset import DatasetError
from demotape.dataset._select import fps_keep
from demotape.dataset.lerobot._grid import choose_fps, empty_slots, on_grid

TICK = 1e9 / 30


def _ticks(ticks: list[int] | np.ndarray, start: int = 1_700_000_000_000_000_000) -> np.ndarray:
    """Stamps of 30 Hz camera ticks as the sim writes them: start + round(k * 1e9 / 30) [ns]."""
    return start + np.round(np.asarray(ticks) * TICK).astype(np.int64)


def test_frames_already_on_a_30_hz_grid_are_all_kept_where_they_are() -> None:
    stamps = _ticks(np.arange(90))
    assert choose_fps([stamps], None) == 30
    grid = on_grid(stamps, 30)
    assert grid.keep.tolist() == list(range(90))
    assert np.abs(grid.offset_ns).max() <= 1  # the sim's stamps are rounded to the nanosecond


def test_frames_thinned_by_slice_fps_go_on_a_15_hz_grid_without_invented_or_repeated_frames() -> None:
    ticks = np.arange(600)
    recorded = np.round(ticks * TICK).astype(np.int64)
    kept_ticks = ticks[fps_keep(recorded, 15.5)]  # what `slice --fps 15.5` keeps: 1 or 2 ticks apart
    assert set(np.diff(kept_ticks).tolist()) == {1, 2}
    stamps = _ticks(kept_ticks)
    assert choose_fps([stamps], None) == 15  # 16 Hz would leave slots without a frame
    assert empty_slots(stamps, 16) > 0
    grid = on_grid(stamps, 15)
    assert len(set(grid.keep.tolist())) == len(grid.keep)  # no frame twice
    assert np.all(np.diff(grid.keep) > 0)
    assert len(grid.keep) == (kept_ticks[-1] - kept_ticks[0] + 1) // 2 + 1  # every slot, one frame each
    assert np.abs(grid.offset_ns).max() <= TICK + 1  # a tick off at most: under half a 15 Hz period
    assert len(stamps) - len(grid.keep) == 9  # what was left out, as the export reports it


def test_a_frame_halfway_between_slots_goes_to_the_later_one_and_the_nearest_frame_wins() -> None:
    stamps = _ticks([0, 1, 2, 3, 4])  # at 15 Hz ticks 1 and 3 lie halfway
    grid = on_grid(stamps, 15)
    assert grid.keep.tolist() == [0, 2, 4]  # slots 1 and 2 each hold an odd tick and an even one: the even is on time
    lone = _ticks([0, 1, 3])  # tick 1 -> slot 1, tick 3 -> slot 2
    assert on_grid(lone, 15).keep.tolist() == [0, 1, 2]


def test_an_asked_for_rate_that_leaves_slots_empty_is_refused_naming_the_one_that_fits() -> None:
    demos = [_ticks(np.arange(0, 60, 2)), _ticks(np.arange(30))]
    assert choose_fps(demos, 10) == 10
    with pytest.raises(DatasetError, match=r"--fps 30: 1 demo\(s\) have grid slots without a recorded frame "
                       r"\(demo 0\); frames are never invented: the highest rate that fits is 15 Hz"):  # fmt: skip
        choose_fps(demos, 30)


def test_a_gap_of_over_a_second_fits_no_rate() -> None:
    with pytest.raises(DatasetError, match="no integer frame rate"):
        choose_fps([_ticks([0, 1, 2, 100])], None)
