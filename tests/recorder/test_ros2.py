"""The header-stamp rule every reader uses: header.stamp in ns, else the log time where the caller has one."""

from __future__ import annotations

import pytest

from demotape.recorder import ros2
from demotape.robot import Twist


def _twist(stamp: int) -> object:
    return ros2.deserialize(ros2.twist_stamped(stamp, "ee", Twist()), "geometry_msgs/msg/TwistStamped")


def test_the_header_stamp_wins_over_the_log_time() -> None:
    assert ros2.stamp_ns(_twist(3_000_000_007), log_time=5) == 3_000_000_007
    assert ros2.stamp_ns(_twist(3_000_000_007)) == 3_000_000_007


def test_a_zero_stamp_falls_back_to_the_log_time_only_when_one_is_given() -> None:
    assert ros2.stamp_ns(_twist(0), log_time=42) == 42
    assert ros2.stamp_ns(_twist(0)) == 0


def test_a_message_without_header_takes_the_log_time() -> None:
    bare = ros2.deserialize(ros2.bool_msg(True), "std_msgs/msg/Bool")
    assert ros2.stamp_ns(bare, log_time=42) == 42
    with pytest.raises(AttributeError):
        ros2.stamp_ns(bare)
