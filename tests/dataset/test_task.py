"""A shard records the task of its sessions (the cup task for inputs that name none), refuses to mix tasks, and
`check` measures the goal of the session's own task."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from demotape.cli import main
from demotape.dataset import DatasetError, ExportConfig, Shard, SliceConfig, export_lerobot, slice_sessions
from demotape.dataset._check_read import read_session
from demotape.dataset.task import session_goal, session_task
from demotape.recorder.config import CheckConfig
from demotape.robot import GoalSpec
from demotape.robot.task.load import load_task
from tests._tasks import session_keys, side_task, yaw_task

CUP = load_task("cup")


def _slice(inputs: tuple[Path, ...], out: Path, **kwargs: object) -> Shard:
    (summary,) = slice_sessions(SliceConfig(inputs, out, (10.0,), **kwargs), warn=lambda line: None)  # type: ignore[arg-type]
    return Shard(summary.path, verify=True)


def test_the_manifest_records_the_task_of_its_sessions(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    task = side_task()
    keys = session_keys(task)
    inputs = tuple(ros2_mcap(session_id=f"{k:032x}", metadata=keys, start_ns=(1 + k) * 10**12) for k in range(2))
    shard = _slice(inputs, tmp_path)
    entry = shard.manifest["task"]
    assert entry == {"name": "sidetest", "digest": task.digest(), "source": "test", "spec": task.to_dict()}
    assert shard.task().digest() == task.digest() and shard.task().goal.yaw_matters
    assert shard.summary()["task"] == {"name": "sidetest", "digest": task.digest(), "source": "test"}


def test_inputs_that_name_no_task_are_the_cup_task(
    ros2_mcap: Callable[..., Path], rosbag2_dir: Callable[..., Path], tmp_path: Path
) -> None:
    old_session = ros2_mcap(session_id="a" * 32)  # a session recorded before tasks were data
    named_cup = ros2_mcap(session_id="b" * 32, metadata={"task": "cup"}, start_ns=2 * 10**12)
    bare, bag = ros2_mcap(start_ns=3 * 10**12), rosbag2_dir(start_ns=4 * 10**12)
    cup_session = ros2_mcap(session_id="c" * 32, metadata=session_keys(CUP), start_ns=5 * 10**12)
    shard = _slice((old_session, named_cup, bare, bag, cup_session), tmp_path)
    assert shard.manifest["task"] == {**CUP.identity(), "spec": CUP.to_dict()}
    assert len(shard.manifest["sources"]) == 5


def test_slicing_sessions_of_different_tasks_is_refused(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    cup = ros2_mcap(session_id="a" * 32)
    mug = ros2_mcap(session_id="b" * 32, metadata=session_keys(yaw_task()), start_ns=2 * 10**12)
    with pytest.raises(DatasetError) as err:
        _slice((cup, mug), tmp_path / "out")
    text = str(err.value)
    assert "different tasks" in text and str(cup) in text and str(mug) in text
    assert f"task cup ({CUP.digest()})" in text and f"task mugtest ({yaw_task().digest()})" in text
    assert not (tmp_path / "out").exists()
    # The same name with another spec is another task too.
    edited = ros2_mcap(session_id="c" * 32, metadata=session_keys(yaw_task("cup")), start_ns=3 * 10**12)
    with pytest.raises(DatasetError, match="the same name, different specs"):
        _slice((cup, edited), tmp_path / "out")


def test_a_session_naming_a_task_without_its_spec_or_with_a_broken_one_is_refused(
    ros2_mcap: Callable[..., Path], tmp_path: Path
) -> None:
    unnamed = ros2_mcap(session_id="a" * 32, metadata={"task": "mug"})
    with pytest.raises(DatasetError, match="names task 'mug' but carries no task_spec"):
        _slice((unnamed,), tmp_path)
    spec = yaw_task().to_dict()
    spec["goal"]["max_tilt_deg"] = 120.0
    broken = ros2_mcap(session_id="b" * 32, metadata={"task": "mugtest", "task_spec": json.dumps(spec)})
    with pytest.raises(DatasetError, match=r"its stored task is not usable: .*goal.max_tilt_deg"):
        _slice((broken,), tmp_path)


def test_extending_a_shard_with_sessions_of_another_task_is_refused(
    ros2_mcap: Callable[..., Path], tmp_path: Path
) -> None:
    base = _slice((ros2_mcap(session_id="a" * 32),), tmp_path / "base")
    mug = ros2_mcap(session_id="b" * 32, metadata=session_keys(yaw_task()), start_ns=2 * 10**12)
    with pytest.raises(DatasetError, match=r"a shard and inputs of different tasks.*task cup.*task mugtest"):
        _slice((mug,), tmp_path / "ext", extend=base.path, name="ext")
    same = ros2_mcap(session_id="c" * 32, start_ns=3 * 10**12)
    assert _slice((same,), tmp_path / "ext", extend=base.path, name="ext").manifest["task"]["name"] == "cup"


def test_a_shard_sliced_before_shards_recorded_a_task_is_the_cup_task(
    ros2_mcap: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shard = _slice((ros2_mcap(session_id="a" * 32),), tmp_path)
    manifest = shard.manifest
    del manifest["task"]
    (shard.path / "manifest.json").write_text(json.dumps(manifest))  # the files' hashes do not cover it
    old = Shard(shard.path, verify=True)
    assert old.task_entry == {**CUP.identity(), "spec": CUP.to_dict()} and old.task().name == "cup"
    assert main(["dataset", "info", str(shard.path)]) == 0
    assert f"task cup (digest {CUP.digest()}, from builtin:cup)" in capsys.readouterr().out


def test_a_lerobot_export_carries_its_task_back_into_a_shard(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    task = side_task()
    shard = _slice((ros2_mcap(session_id="a" * 32, metadata=session_keys(task)),), tmp_path / "shards")
    out = tmp_path / "lerobot"
    export_lerobot(ExportConfig(shard.path, out, "lerobot", images=True))
    assert json.loads((out / "meta" / "demotape.json").read_text())["task"]["digest"] == task.digest()
    again = _slice((out,), tmp_path / "again")
    assert again.manifest["task"]["digest"] == task.digest()
    # Mixed with a cup session, it is refused like any session of another task.
    with pytest.raises(DatasetError, match="different tasks"):
        _slice((out, ros2_mcap(session_id="b" * 32, start_ns=9 * 10**12)), tmp_path / "mixed")


def test_check_reads_the_goal_of_the_sessions_task() -> None:
    task = yaw_task()
    assert session_goal(session_keys(task)) == task.goal
    legacy = {"goal": json.dumps({"height_m": 0.3, "min_height_m": 0.2, "max_height_m": 0.4})}
    assert session_goal(legacy) == GoalSpec(standoff_m=0.3, min_standoff_m=0.2, max_standoff_m=0.4)
    assert session_goal({}) is None  # a real arm's session: no goal to test
    # The player's decoded metadata holds the spec as a dict.
    assert session_task({"task_spec": task.to_dict()}).digest() == task.digest()


def test_check_measures_the_goal_with_the_targets_recorded_yaw(tmp_path: Path) -> None:
    from mcap.writer import Writer

    from demotape.dataset._check_rules import _goal_distance
    from demotape.recorder import ros2
    from demotape.robot import Pose
    from demotape.robot.geometry import quat_xyzw_from_matrix

    task, yaw = yaw_task(), np.radians(40.0)
    cup = np.array([0.45, 0.0, 0.0])
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # the goal's camera x axis for the cup turned by 40 degrees
    z = np.array([0.0, 0.0, -1.0])
    flange = Pose(*task.goal.aim(cup, yaw), *quat_xyzw_from_matrix(np.column_stack([x, np.cross(z, x), z])))
    path = tmp_path / "turned.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        w.add_metadata("demotape.session", {"session_id": "d" * 32, **session_keys(task)})
        topics = (
            ("/camera/image/compressed", "sensor_msgs/msg/CompressedImage"),
            ("/world/cup_pose", "geometry_msgs/msg/PoseStamped"),
            ("/robot/ee_pose", "geometry_msgs/msg/PoseStamped"),
        )
        for topic, msgtype in topics:
            w.register_channel(topic, "cdr", w.register_schema(msgtype, "ros2msg", ros2.schema_text(msgtype)))
        t = 10**9
        w.add_message(1, t, ros2.compressed_image(t, "cam", bytes.fromhex("ffd8ffd9")), t)
        turned = Pose(*cup, 0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
        w.add_message(2, t, ros2.pose_stamped(t, "base", turned), t)
        w.add_message(3, t, ros2.pose_stamped(t, "base", flange), t)
        w.finish()
    c = read_session(path, CheckConfig())
    assert c.goal == task.goal
    np.testing.assert_allclose(c.target_yaw, [yaw])
    distance, reached = _goal_distance(c, t)  # type: ignore[misc]
    assert distance == pytest.approx(0.0, abs=1e-6) and reached
    c.target_yaw = np.zeros(1)  # as if the target were not turned: the camera is 40 degrees off the goal's yaw
    assert _goal_distance(c, t) == (pytest.approx(0.0, abs=1e-6), False)
