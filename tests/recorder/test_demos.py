"""The record-button rule: demos are runs of "on", however often the state is re-published."""

from __future__ import annotations

import numpy as np
import pytest

from demotape.recorder.demos import demo_at, demo_intervals, demo_of_messages


def test_a_republished_on_continues_the_demo_it_is_part_of() -> None:
    # The recorder re-publishes the state at 1 Hz: on, on, on is one demo; off, on starts the next.
    on = [False, True, True, True, False, False, True, True]
    np.testing.assert_array_equal(demo_of_messages(on), [-1, 0, 0, 0, -1, -1, 1, 1])


def test_a_first_message_that_is_on_starts_demo_zero() -> None:
    np.testing.assert_array_equal(demo_of_messages([True, False, True]), [0, -1, 1])


def test_demo_at_takes_the_latest_message_at_or_before_and_is_off_before_the_first() -> None:
    stamps = np.array([10, 20, 30], dtype=np.int64)
    demo = demo_at(np.array([0, 10, 19, 20, 29, 30, 99], dtype=np.int64), stamps, [True, False, True])
    np.testing.assert_array_equal(demo, [-1, 0, 0, -1, -1, 1, 1])


def test_demo_at_without_button_messages_is_all_off() -> None:
    demo = demo_at(np.arange(3, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool))
    np.testing.assert_array_equal(demo, [-1, -1, -1])


def test_a_demo_on_at_the_end_of_the_file_lasts_until_the_end() -> None:
    stamps = np.array([0, 10, 20, 30, 40], dtype=np.int64)
    starts, ends = demo_intervals(stamps, [True, True, False, True, True], end_ns=100)
    np.testing.assert_array_equal(starts, [0, 30])
    np.testing.assert_array_equal(ends, [20, 100])


def test_intervals_keep_uint64_stamps_past_int64() -> None:
    # A foreign MCAP's log times are uint64; the top bit must survive.
    base = 2**63
    stamps = np.array([base, base + 5], dtype=np.uint64)
    starts, ends = demo_intervals(stamps, [True, False], end_ns=base + 9)
    assert starts.dtype == np.uint64 and (int(starts[0]), int(ends[0])) == (base, base + 5)


def test_no_button_messages_means_no_demos() -> None:
    starts, ends = demo_intervals(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool), end_ns=5)
    assert len(starts) == len(ends) == 0


@pytest.mark.parametrize("seed", range(5))
def test_intervals_and_demo_at_agree(seed: int) -> None:
    rng = np.random.default_rng(seed)
    stamps = np.sort(rng.choice(1000, size=40, replace=False)).astype(np.int64)
    on = rng.random(40) < 0.6
    starts, ends = demo_intervals(stamps, on, end_ns=1000)
    query = np.arange(1000, dtype=np.int64)
    inside = (query[:, None] >= starts) & (query[:, None] < ends)
    expected = np.where(inside.any(axis=1), inside.argmax(axis=1), -1)
    np.testing.assert_array_equal(demo_at(query, stamps, on), expected)
