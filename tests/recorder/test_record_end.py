"""A scripted recording ends at --minutes, or, with a demo in progress then, once that demo ends: a fresh recording
never stops inside a demo that `check` would call unfinished."""

from __future__ import annotations

from pathlib import Path

from demotape.dataset.check import check
from demotape.recorder import RecordConfig, record_session, topics
from demotape.robot import SimConfig
from tests._mcap import read_topics

RATE_HZ = SimConfig().rate_hz  # the sim's camera and command rate [Hz]


def test_a_recording_that_ends_inside_a_demo_finishes_it_and_says_how_long_it_took(tmp_path: Path) -> None:
    # seed 0's first demo starts before 15 s and ends after it (at 19.7 s)
    result = record_session(RecordConfig(out_dir=tmp_path, minutes=0.25, camera_size=32, seed=0))
    assert result.demos == 1 and 0 < result.finishing_s <= 45.0
    assert result.frames == round(0.25 * 60 * RATE_HZ + result.finishing_s * RATE_HZ)
    button = [m.data for _, m in read_topics(result.path)[topics.RECORDING.name]]  # mcap-ros2-support
    assert button[-1] is False and True in button  # the demo ended before the file did
    (report,) = check([result.path]).inputs
    assert [f.check for f in report.findings if f.check in ("goal_not_reached", "wrong_way")] == []


def test_a_recording_that_ends_between_demos_ends_on_the_minute(tmp_path: Path) -> None:
    result = record_session(RecordConfig(out_dir=tmp_path, minutes=0.2, camera_size=32, seed=0))
    assert result.finishing_s == 0.0 and result.frames == round(0.2 * 60 * RATE_HZ)
