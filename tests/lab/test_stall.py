"""The stall rule: a sim trial whose camera stands still away from the goal ends there, as a failure."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from demotape.cli import main
from demotape.lab import DeployConfig, ExperimentConfig, LabError, load_poses, run_trial
from demotape.lab._deploy_report import _report, _trial
from demotape.lab.stall import STALL_DEG, STALL_M, StallWatch
from demotape.recorder.info import inspect_mcap
from demotape.robot import Pose, load_task


def _pose(x: float = 0.4, yaw_deg: float = 0.0) -> Pose:
    half = math.radians(yaw_deg) / 2
    return Pose(x, 0.0, 0.3, 0.0, 0.0, math.sin(half), math.cos(half))


def test_a_pose_held_for_the_whole_window_is_still_and_not_before() -> None:
    watch = StallWatch(5)
    assert [watch.still(_pose()) for _ in range(6)] == [False] * 4 + [True] * 2


def test_moving_or_turning_past_the_limits_anywhere_in_the_window_is_not_still() -> None:
    watch = StallWatch(5)
    for k in range(10):  # under the limit per tick, over it across the window: a slow approach
        assert not watch.still(_pose(0.4 + k * STALL_M / 3))
    turning = StallWatch(5)
    for k in range(10):
        assert not turning.still(_pose(yaw_deg=k * STALL_DEG / 3))
    back = StallWatch(3)  # out and back again: the window still holds the excursion
    assert [back.still(_pose(x)) for x in (0.4, 0.41, 0.4)] == [False] * 3
    jitter = StallWatch(4)  # sensor-noise-sized motion is rest
    assert jitter.still(_pose(0.4)) is False
    assert [jitter.still(_pose(0.4 + d)) for d in (3e-4, -3e-4, 1e-4)] == [False, False, True]


def test_clear_starts_the_window_again() -> None:
    watch = StallWatch(3)
    assert [watch.still(_pose()) for _ in range(3)] == [False, False, True]
    watch.clear()
    assert [watch.still(_pose()) for _ in range(3)] == [False, False, True]


class _Still:
    """Holds still (zero twist) wherever it is."""

    def __init__(self) -> None:
        self.meta: dict[str, Any] = {}

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return np.zeros(6)


class _Constant:
    """Always asks for one camera-frame twist: a runaway, until the safety workspace holds it."""

    def __init__(self, twist: list[float]) -> None:
        self.meta: dict[str, Any] = {}
        self._twist = np.array(twist)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return self._twist


def test_an_arm_at_rest_away_from_the_goal_ends_as_stalled(tmp_path: Path) -> None:
    far = load_poses(None)[5]
    config = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=4.0, stall_s=1.0, camera_size=32)
    result = run_trial(config, _Still(), far, 0)
    assert not result.success and result.time_to_goal_s is None
    assert result.steps == 30 and result.stalled_s == pytest.approx(1.0)  # the first tick the window is full
    outcome = json.loads(inspect_mcap(result.path)["metadata"]["demotape.summary"]["outcome"])
    assert outcome["success"] is False and outcome["stalled_s"] == pytest.approx(1.0)
    assert _trial(result)["stalled_s"] == result.stalled_s
    report = _report(config, load_task("cup"), [far], [result])
    assert report["overall"]["stalled"] == 1 and report["overall"]["successes"] == 0


def test_without_the_rule_the_same_trial_runs_to_its_timeout(tmp_path: Path) -> None:
    config = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=2.0, stall_s=None, camera_size=32)
    result = run_trial(config, _Still(), load_poses(None)[5], 0)
    assert result.steps == 60 and result.stalled_s is None and not result.success
    assert "stalled_s" not in _trial(result)  # such reports read as before the rule
    assert "stalled_s" not in json.loads(inspect_mcap(result.path)["metadata"]["demotape.summary"]["outcome"])


def test_a_moving_arm_is_not_stalled_and_a_pinned_runaway_is(tmp_path: Path) -> None:
    config = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=30.0, stall_s=1.0, camera_size=32)
    start = load_poses(None)[0]
    # Sideways at 5 cm/s, then sliding down the workspace's wall at a few mm/s: moving all along, never stalled.
    sideways = run_trial(config, _Constant([0.05, 0, 0, 0, 0, 0]), start, 0)
    assert sideways.stalled_s is None and sideways.steps == 900 and sideways.final_offset_m > 0.3
    # Backing away from the table until the workspace holds it: it rests there, and the rule ends the trial.
    backing = run_trial(config, _Constant([0, 0, -0.05, 0, 0, 0]), start, 0)
    assert backing.stalled_s is not None and 2.0 < backing.stalled_s < 30.0 and not backing.success
    assert backing.steps == round(backing.stalled_s * 30)


def test_the_stall_rule_is_validated_and_the_flag_takes_none(tmp_path: Path) -> None:
    with pytest.raises(LabError, match=r"stall_s must be >= 0\.1 s or None"):
        DeployConfig(tmp_path / "p.pt", tmp_path, stall_s=0.0)
    with pytest.raises(LabError, match=r"ExperimentConfig\.stall_s must be >= 0\.1 s"):
        ExperimentConfig(tmp_path / "study", stall_s=math.inf)
    with pytest.raises(SystemExit) as exc:
        main(["deploy", str(tmp_path / "p.pt"), "--out", str(tmp_path / "o"), "--stall", "-1"])
    assert exc.value.code == 2
    assert DeployConfig(tmp_path / "p.pt", tmp_path).stall_s == 5.0


def test_the_replay_tool_says_when_another_rule_would_have_ended_a_recorded_trial(tmp_path: Path) -> None:
    config = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=4.0, stall_s=None, camera_size=32)
    run_trial(config, _Still(), load_poses(None)[5], 0)  # at rest from the first tick, run to its 4 s
    tool = Path(__file__).parents[2] / "tools" / "stall_replay.py"
    out = subprocess.run(
        [sys.executable, str(tool), str(tmp_path), "--setting", "1:2:1", "--setting", "5:2:1"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "1 trials, 0 reached the goal, 1 failed (0 ended by the recorded rule)" in out
    assert "| 1 | 2 | 1 | 0 | 1 of 1 | 1 |" in out  # a 1 s window ends it at 1 s
    assert "| 5 | 2 | 1 | 0 | 0 of 1 | 4 |" in out  # a 5 s window never fills in 4 s
