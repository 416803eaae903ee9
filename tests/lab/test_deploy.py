"""`deploy`: the closed loop in the sim, every trial a deploy session, a seeded and repeatable protocol."""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from demotape.lab import DEFAULT_POSES, DeployConfig, LabError, deploy, load_poses, run_trial
from demotape.recorder.info import inspect_mcap
from demotape.recorder.ros2 import deserialize
from demotape.robot import Observation, StartPose, builtin_names, load_task

deploy_module = importlib.import_module("demotape.lab._sim_trial")  # where a trial opens its SimRobot

POSES = """
[[pose]]
name = "near"
offset = [0.03, 0.0, 0.0]
tilt = [0, 3]

[[pose]]
name = "side"
offset = [-0.08, 0.06, 0.05]
tilt = [-5, 0]
yaw = 30
"""


@pytest.fixture
def poses(tmp_path: Path) -> Path:
    path = tmp_path / "poses.toml"
    path.write_text(POSES)
    return path


def test_default_pose_set_is_five_close_and_four_far() -> None:
    names = [p.name for p in DEFAULT_POSES]
    assert len(names) == 9 and sum(n.startswith("close") for n in names) == 5
    near = [np.linalg.norm(p.offset) for p in DEFAULT_POSES[:5]]
    far = [np.linalg.norm(p.offset) for p in DEFAULT_POSES[5:]]
    assert max(near) < min(far)


def test_deploy_records_every_trial_and_reports(policy_path: Path, poses: Path, tmp_path: Path) -> None:
    config = DeployConfig(policy_path, tmp_path / "out", trials=2, poses=poses, timeout_s=1.0, camera_size=64)
    report = deploy(config)
    assert json.loads((tmp_path / "out" / "report.json").read_text()) == json.loads(json.dumps(report))
    assert report["overall"]["trials"] == 4 and [p["pose"] for p in report["poses"]] == ["near", "side"]
    firsts = []
    for trial in report["trials"]:
        info = inspect_mcap(trial["path"])
        assert info["complete"] and info["metadata"]["demotape.session"]["kind"] == "deploy"
        n = info["topics"]["/camera/image/compressed"]["count"]
        assert n == trial["steps"] and info["topics"]["/policy/twist"]["count"] == n
        outcome = json.loads(info["metadata"]["demotape.summary"]["outcome"])
        assert outcome["success"] == trial["success"] and outcome["pose"] == trial["pose"]
        stored = json.loads(info["metadata"]["demotape.session"]["trial"])["pose"]
        assert stored == next(p.to_dict() for p in load_poses(poses) if p.name == trial["pose"])
        with open(trial["path"], "rb") as f:
            firsts.append(next(m.data for _, _, m in make_reader(f).iter_messages(topics=["/robot/ee_pose"])))
    assert firsts[0] != firsts[1]  # a pose's two trials start from different (seeded) perturbations
    again = deploy(DeployConfig(policy_path, tmp_path / "again", trials=2, poses=poses, timeout_s=1.0, camera_size=64))
    assert [t["final_offset_m"] for t in again["trials"]] == [t["final_offset_m"] for t in report["trials"]]
    with pytest.raises(LabError, match="--force"):
        deploy(config)


def test_trials_in_worker_processes_are_the_trials_of_one_process(
    policy_path: Path, poses: Path, tmp_path: Path
) -> None:
    one = deploy(DeployConfig(policy_path, tmp_path / "one", trials=2, poses=poses, timeout_s=1.0, camera_size=64))
    seen: list[int] = []
    two = deploy(
        DeployConfig(policy_path, tmp_path / "two", trials=2, poses=poses, timeout_s=1.0, camera_size=64, workers=2),
        progress=lambda stage, done, total: seen.append(done),
    )
    assert [(t["pose"], t["trial"], t["steps"]) for t in two["trials"]] == [
        (t["pose"], t["trial"], t["steps"]) for t in one["trials"]
    ]
    np.testing.assert_allclose(
        [t["final_offset_m"] for t in two["trials"]], [t["final_offset_m"] for t in one["trials"]], atol=1e-9
    )
    assert seen[0] == 0 and seen[-1] == 4 and sorted(seen) == seen
    assert all(Path(t["path"]).parent == tmp_path / "two" for t in two["trials"])
    with pytest.raises(LabError, match="workers must be >= 1"):
        DeployConfig(policy_path, tmp_path, workers=0)


def test_the_held_out_pose_set_has_the_default_sets_spread_and_other_poses() -> None:
    held = load_poses("holdout")
    assert len(held) == 9 and sum(p.name.startswith("hold-close") for p in held) == 5
    near = [np.linalg.norm(p.offset) for p in held[:5]]
    far = [np.linalg.norm(p.offset) for p in held[5:]]
    assert max(near) < min(far)
    assert not {p.offset for p in held} & {p.offset for p in DEFAULT_POSES}
    assert load_poses("default") == load_poses(None)


@pytest.mark.parametrize("pose_set", ["default", "holdout"])
def test_the_cup_is_in_view_at_every_start_pose(pose_set: str) -> None:
    from demotape.lab._sim_trial import _start_pose
    from demotape.robot import GoalSpec, SimConfig, SimRobot

    goal = GoalSpec()
    for pose in load_poses(pose_set):
        with SimRobot(SimConfig(camera_width=96, camera_height=96)) as sim:
            sim.set_joints(sim.solve_ik(*_start_pose(sim, goal, pose, np.zeros(6))))
            image = sim.observe().image
        red = (image[:, :, 0] > 150) & (image[:, :, 1] < 80)  # the cup's wall and rim
        assert red.sum() >= 20, f"{pose.name}: the cup is not in view at the start"


@pytest.mark.parametrize("task_name", builtin_names())
def test_every_built_in_start_pose_is_reachable_with_the_goal_in_view(task_name: str) -> None:
    """The goal point lies within the half field of view (30 degrees) at every start pose of every set."""
    from demotape.lab._sim_trial import _start_pose
    from demotape.robot import SimConfig, SimRobot

    task = load_task(task_name)
    for set_name in ("default", "holdout"):
        for pose in load_poses(set_name, task):
            with SimRobot(SimConfig(camera_width=32, camera_height=32), task=task) as sim:
                sim.set_joints(sim.solve_ik(*_start_pose(sim, task.goal, pose, np.zeros(6))))
                frame = task.goal.frame(sim.target_position(), sim.target_yaw())
                to_point = frame.point - sim.ee_position()
                axis = sim.ee_rotation()[:, 2]
                angle = np.degrees(np.arccos(axis @ to_point / np.linalg.norm(to_point)))
            assert angle < 30.0, f"{task_name} {set_name} {pose.name}: the goal point is {angle:.0f} deg off axis"


class _NaNPolicy:
    def __init__(self) -> None:
        self.meta: dict[str, Any] = {}

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return np.full(6, np.nan)


def test_a_non_finite_policy_output_is_applied_as_zero_twist(tmp_path: Path) -> None:
    config = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=0.5, camera_size=32)
    result = run_trial(config, _NaNPolicy(), load_poses(None)[0], 0)
    assert result.nonfinite_outputs == result.steps == 15 and not result.success
    with open(result.path, "rb") as f:
        joints = [
            deserialize(m.data, "sensor_msgs/msg/JointState").position
            for _, _, m in make_reader(f).iter_messages(topics=["/robot/joint_states"])
        ]
    # Zero twist, and the start pose is inside the workspace: the arm holds still.
    np.testing.assert_allclose(np.array(joints), np.array(joints[:1]).repeat(len(joints), axis=0), atol=1e-12)
    info = inspect_mcap(result.path)
    assert info["topics"]["/policy/twist"]["count"] == result.steps


class _SeeingPolicy:
    """Keeps every image it is shown; holds still."""

    def __init__(self) -> None:
        self.meta: dict[str, Any] = {}
        self.seen: list[np.ndarray] = []

    def __call__(self, image: np.ndarray) -> np.ndarray:
        self.seen.append(image.copy())
        return np.zeros(6)


def test_the_policy_sees_each_frame_exactly_as_the_session_records_it(tmp_path: Path) -> None:
    # The trainer learns from the recorded JPEG; a policy shown the raw render instead sees images it never
    # trained on. Decoded here by cv2 on its own, the recorded frames are the policy's inputs to the byte.
    config = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=0.5, camera_size=64)
    policy = _SeeingPolicy()
    result = run_trial(config, policy, load_poses(None)[0], 0)
    with open(result.path, "rb") as f:
        recorded = [
            cv2.cvtColor(cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
            for m in (
                deserialize(msg.data, "sensor_msgs/msg/CompressedImage")
                for _, _, msg in make_reader(f).iter_messages(topics=["/camera/image/compressed"])
            )
        ]
    assert len(recorded) == len(policy.seen) == result.steps
    for shown, stored in zip(policy.seen, recorded, strict=True):
        np.testing.assert_array_equal(shown, stored)


def test_a_trial_reports_its_final_yaw_where_the_goal_fixes_it(tmp_path: Path) -> None:
    from demotape.lab._deploy_report import _trial

    mug = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=0.3, camera_size=32, task="mug", force_task=True)
    result = run_trial(mug, _SeeingPolicy(), load_poses(None, load_task("mug"))[0], 0)
    outcome = json.loads(inspect_mcap(result.path)["metadata"]["demotape.summary"]["outcome"])
    assert result.final_yaw_deg is not None and result.final_yaw_deg == outcome["final_yaw_deg"] > 0
    assert _trial(result)["final_yaw_deg"] == result.final_yaw_deg
    cup = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=0.3, camera_size=32)
    plain = run_trial(cup, _SeeingPolicy(), load_poses(None)[0], 0)
    assert plain.final_yaw_deg is None and "final_yaw_deg" not in _trial(plain)  # such reports read as before


def test_a_start_pose_is_stored_as_its_file_writes_it(poses: Path, tmp_path: Path) -> None:
    """A pose file's entry, a task spec's [[poses.SET]] table and a deploy session's `trial` metadata hold the
    same layout: name, offset, tilt, yaw, and cup_xy only where the pose places the target."""
    near, side = load_poses(poses)
    assert near == StartPose(name="near", offset=(0.03, 0.0, 0.0), tilt=(0.0, 3.0))
    assert side.to_dict() == {"name": "side", "offset": [-0.08, 0.06, 0.05], "tilt": [-5.0, 0.0], "yaw": 30.0}
    placed = [{"name": "placed", "offset": [0.1, 0.0, 0.0], "tilt": [0.0, 0.0], "yaw": 0.0, "cup_xy": [0.5, 0.1]}]
    (tmp_path / "placed.json").write_text(json.dumps(placed))
    assert [p.to_dict() for p in load_poses(tmp_path / "placed.json")] == placed
    assert [p.to_dict() for p in DEFAULT_POSES] == load_task("cup").to_dict()["poses"]["default"]


def test_bad_pose_files_are_clear(tmp_path: Path) -> None:
    bad = tmp_path / "p.toml"
    bad.write_text("[[pose]]\nname = 'x'\n")
    with pytest.raises(LabError, match="needs offset"):
        load_poses(bad)
    with pytest.raises(LabError, match="no such pose file"):
        load_poses(tmp_path / "none.toml")
    (tmp_path / "p.json").write_text(json.dumps([{"offset": [0.1, 0, 0]}]))
    assert load_poses(tmp_path / "p.json")[0].name == "pose-1"


class _ConstantPolicy:
    """Always asks to move along the camera's x axis at 3 cm/s."""

    def __init__(self) -> None:
        self.meta: dict[str, Any] = {}
        self.calls = 0

    def __call__(self, image: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.array([0.03, 0.0, 0.0, 0.0, 0.0, 0.0])


class _FrozenCameraSim(deploy_module.SimRobot):
    """A sim whose camera stops delivering new frames from tick 10 to tick 29: observe repeats tick 9's."""

    def observe(self) -> Observation:
        obs = super().observe()
        tick = round((obs.stamp_ns - self._start_ns) * self.rate_hz / 1e9)
        if tick == 9:
            self.frozen = obs
        return self.frozen if 10 <= tick < 30 else obs


def test_no_new_image_for_over_0_2_s_commands_zero_twist(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(deploy_module, "SimRobot", _FrozenCameraSim)
    config = DeployConfig(tmp_path / "unused.pt", tmp_path, timeout_s=40 / 30, camera_size=32)
    policy = _ConstantPolicy()
    result = run_trial(config, policy, load_poses(None)[5], 0)
    # Ticks 10..15 see a frame at most 0.2 s old (6 periods) and act on it; ticks 16..29 stop the arm.
    assert result.stale_image_ticks == 14 and policy.calls == result.steps - 14 == 26
    with open(result.path, "rb") as f:
        reader = make_reader(f)
        applied = [
            deserialize(m.data, "geometry_msgs/msg/TwistStamped").twist.linear.x
            for _, _, m in reader.iter_messages(topics=["/robot/twist"])
        ]
    assert applied[16:30] == [0.0] * 14 and all(v != 0.0 for v in applied[:16] + applied[30:])
    info = inspect_mcap(result.path)
    assert info["topics"]["/camera/image/compressed"]["count"] == result.steps - 20  # frame 9 once, not 21 times
    assert json.loads(info["metadata"]["demotape.summary"]["outcome"])["stale_image_ticks"] == 14


def test_a_custom_workspace_is_used_and_recorded(tmp_path: Path) -> None:
    ws = tmp_path / "ws.toml"
    ws.write_text("gain = 3.0\n[[sphere]]\ncenter = [0.0, 0.0, 0.1625]\nradius = 0.8\n[tilt]\nmax_deg = 20.0\n")
    config = DeployConfig(tmp_path / "unused.pt", tmp_path / "out", timeout_s=0.2, camera_size=32, workspace=ws)
    config.out_dir.mkdir()
    result = run_trial(config, _ConstantPolicy(), load_poses(None)[0], 0)
    recorded = json.loads(inspect_mcap(result.path)["metadata"]["demotape.session"]["safety_workspace"])
    assert recorded["gain"] == 3.0 and recorded["tilt"]["max_deg"] == 20.0
    ws.write_text("[[sphere]]\nradius = 'big'\n")
    with pytest.raises(LabError, match=r"ws\.toml: workspace volume"):
        run_trial(config, _ConstantPolicy(), load_poses(None)[0], 0)


def test_a_trial_that_fails_twice_in_a_worker_process_is_reported(
    policy_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    poses = tmp_path / "poses.json"
    poses.write_text('[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "gone", "offset": [3.0, 0.0, 0.0]}]')
    out = tmp_path / "out"
    config = DeployConfig(policy_path, out, trials=1, poses=poses, timeout_s=0.5, camera_size=64, workers=2)
    # Deploy solves every start first and refuses this one before anything runs:
    refused = r"^start pose gone, trial 0 \(deploy seed 0\): no joint solution .* nothing was run"
    with pytest.raises(LabError, match=refused):
        deploy(config)
    assert not out.exists()
    # A trial that fails in its worker all the same (here: past that check) is reported with its error.
    monkeypatch.setattr(importlib.import_module("demotape.lab.deploy"), "unreachable_starts", lambda *args: [])
    with pytest.raises(LabError, match="1 of 2 trials failed twice; deploy/gone/0: LabError: start pose gone"):
        deploy(config)
    assert not (out / "report.json").exists()
