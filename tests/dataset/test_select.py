"""The slicing arithmetic: demo clock across inputs, demo frames, pairing, --fps spacing, whole-demo splits."""

from __future__ import annotations

import numpy as np

from demotape.dataset import _select


def test_gaps_between_inputs_count_up_to_max_gap() -> None:
    s = 1_000_000_000
    # Input 0 lasts 60 s; input 1 starts 30 s later; input 2 starts 500 s after input 1 ends.
    offsets = _select.demo_clock_offsets([0, 90 * s, 700 * s], [60 * s, 200 * s, 760 * s], max_gap_ns=120 * s)
    assert offsets == [0, 90 * s, 90 * s + 110 * s + 120 * s]


def test_overlapping_inputs_count_no_negative_gap() -> None:
    assert _select.demo_clock_offsets([0, 10], [100, 200], max_gap_ns=50) == [0, 100]


def test_demo_index_follows_the_button() -> None:
    images = np.arange(10, dtype=np.int64) * 10
    button_t = np.array([5, 25, 55, 75], dtype=np.int64)
    button_v = np.array([False, True, False, True])
    # The state at an image is the latest button message at or before it; off before the first.
    np.testing.assert_array_equal(
        _select.demo_index_from_button(images, button_t, button_v), [-1, -1, -1, 0, 0, 0, -1, -1, 1, 1]
    )


def test_repeated_on_messages_are_one_demo() -> None:
    images = np.arange(6, dtype=np.int64)
    demo = _select.demo_index_from_button(images, np.array([0, 2, 4]), np.array([True, True, True]))
    np.testing.assert_array_equal(demo, [0, 0, 0, 0, 0, 0])


def test_pairing_takes_the_latest_at_or_before_within_max_age() -> None:
    images = np.array([100, 200, 300, 400], dtype=np.int64)
    twists = np.array([100, 150, 310, 320], dtype=np.int64)
    np.testing.assert_array_equal(_select.pair(images, twists, max_age_ns=100), [0, 1, -1, 3])
    np.testing.assert_array_equal(_select.pair(images, twists, max_age_ns=10), [0, -1, -1, -1])


def test_fps_keeps_evenly_spaced_frames_of_recorded_time() -> None:
    period = round(1e9 / 30)
    stamps = np.arange(300, dtype=np.int64) * period
    demo = np.repeat([0, 1, 2], 100)
    stamps[100:] += 5_000_000_000  # a paused stretch between demos: the recorded clock stops
    recorded, step = _select.recorded_time_ns(stamps, demo, period)
    assert recorded[-1] == 299 * period + 2 * 0  # pauses are not recorded time
    keep = _select.fps_keep(recorded, 10.0)
    assert keep.sum() == 100  # 10 s of recorded time at 10 per second
    np.testing.assert_array_equal(np.flatnonzero(keep)[:4], [0, 3, 6, 9])
    assert _select.fps_keep(recorded, None).all()
    assert step.sum() == 300 * period


def test_val_split_is_by_whole_demo_and_seeded() -> None:
    keys = [("s", k) for k in range(20)]
    a = _select.val_demos(keys, 0.1, seed=0)
    assert a == _select.val_demos(list(reversed(keys)), 0.1, seed=0)
    assert len(a) == 2 and a <= set(keys)
    assert a != _select.val_demos(keys, 0.1, seed=1)
    assert len(_select.val_demos(keys[:3], 0.1, seed=0)) == 1  # at least one when there are two or more
    assert _select.val_demos(keys[:1], 0.5, seed=0) == set()
    assert _select.val_demos(keys, 0.0, seed=0) == set()


def test_val_split_follows_the_demos_content_not_the_session_id() -> None:
    """Two recordings of one seed have different random session ids and the same demos: the same split."""
    content = {k: f"0:{1000 * k}:{30 + k}" for k in range(20)}
    splits = []
    for session_id in ("a" * 32, "b" * 32, "c" * 32):
        keys = [(session_id, k) for k in range(20)]
        held = _select.val_demos(keys, 0.2, seed=0, content={(session_id, k): v for k, v in content.items()})
        splits.append(sorted(k for _, k in held))
    assert splits[0] == splits[1] == splits[2] and len(splits[0]) == 4
    by_id = [sorted(k for _, k in _select.val_demos([(s * 32, k) for k in range(20)], 0.2, seed=0)) for s in "abc"]
    assert len({tuple(s) for s in by_id}) > 1  # without content the id decides, and ids differ per recording
