"""`demotape.gym`: every task as a Gymnasium env whose episodes are deploy's trials (same starts, ticks, safety
clip and goal test), Gymnasium's own checker passing, bad actions refused, episodes recorded as deploy sessions."""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the gym extra is not installed (pip install 'demotape[gym]')")

import demotape.gym as dgym  # noqa: E402 (after the skip)
from demotape.lab import DeployConfig, LabError, deploy  # noqa: E402
from demotape.lab.gym import GYM_MISSING, GymConfig, GymMissingError  # noqa: E402
from demotape.recorder.info import inspect_mcap  # noqa: E402
from demotape.robot import Pose, builtin_names, load_task  # noqa: E402

POSES = """
[[pose]]
name = "at"
offset = [0.0, 0.0, 0.0]

[[pose]]
name = "off"
offset = [0.07, -0.04, 0.05]
tilt = [4, -6]
yaw = 25
"""


@pytest.fixture
def poses(tmp_path: Path) -> Path:
    path = tmp_path / "poses.toml"
    path.write_text(POSES)
    return path


def test_every_built_in_task_is_registered_with_its_time_limit() -> None:
    assert tuple(f"demotape/{name}-v0" for name in builtin_names()) == dgym.ENV_IDS
    for name in builtin_names():
        spec = gym.spec(f"demotape/{name}-v0")
        assert spec.max_episode_steps == round(load_task(name).goal.time_limit_s * 30)
    env = gym.make("demotape/cup-v0", camera_size=32)
    assert "TimeLimit" in str(env) and env.spec.max_episode_steps == 1800


@pytest.mark.parametrize("name", builtin_names())
def test_gymnasiums_env_checker_passes_for_every_built_in_task(name: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(f"demotape/{name}-v0", camera_size=32, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_a_spec_file_makes_an_env_of_its_task(tmp_path: Path) -> None:
    from demotape.robot.task import builtin_text

    path = tmp_path / "my_press.toml"
    path.write_text(builtin_text("press").replace('name = "press"', 'name = "my-press"'))
    env = dgym.make(str(path), camera_size=32, timeout_s=2.0)
    assert env.spec.id == "demotape/my-press-v0" and env.spec.max_episode_steps == 60
    obs, info = env.reset(seed=1)
    assert obs["pixels"]["wrist"].shape == (32, 32, 3) and "stage" in info
    env.close()
    with pytest.raises(LabError, match="no such"):
        dgym.make(str(tmp_path / "missing.toml"))


@pytest.mark.parametrize(
    ("action", "says"),
    [
        (np.zeros(3), r"shape \(3,\), expected \(6,\): vx, vy, vz, wx, wy, wz"),
        (np.array([0, 0, np.nan, 0, 0, 0]), r"action\[2\] \(vz\) is nan"),
        (np.array([0, 0, 0, 0, 0, 1.5]), r"action\[5\] \(wz\) = 1.5 is outside the action space's \[-1, 1\]"),
        ("fast", r"not an array of numbers"),
    ],
)
def test_a_bad_action_is_refused_naming_what_is_wrong(action: Any, says: str) -> None:
    env = gym.make("demotape/cup-v0", camera_size=32)
    env.reset(seed=0)
    with pytest.raises(gym.error.InvalidAction, match=says) as refused:
        env.step(action)
    assert isinstance(refused.value, LabError) and isinstance(refused.value, ValueError)
    env.step(np.zeros(6))  # the episode goes on after a refusal
    env.close()


def test_a_gripper_tasks_action_has_the_gripper_and_its_state_the_opening() -> None:
    env = gym.make("demotape/pick-place-v0", camera_size=32)
    names = env.unwrapped.layout
    assert names.action[-1] == "gripper" and names.state[-1] == "gripper_opening" and len(names.state) == 14
    env.reset(seed=0)
    with pytest.raises(gym.error.InvalidAction, match=r"action\[6\] \(gripper\) = 2 .*\[0, 1\]"):
        env.step(np.array([0, 0, 0, 0, 0, 0, 2.0]))
    env.close()


def test_config_errors_name_the_field() -> None:
    with pytest.raises(LabError, match=r"GymConfig.trials must be >= 1"):
        GymConfig(trials=0)
    with pytest.raises(LabError, match=r"GymConfig.camera_size"):
        gym.make("demotape/cup-v0", camera_size=4)
    with pytest.raises(LabError, match="no condition set or condition 'foggy'"):
        gym.make("demotape/cup-v0", condition="foggy")


def test_without_gymnasium_the_import_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from demotape.lab.gym import gymnasium

    monkeypatch.setitem(sys.modules, "gymnasium", None)  # an import of it now fails
    with pytest.raises(GymMissingError, match=r"pip install 'demotape\[gym\]'") as missing:
        gymnasium()
    assert str(missing.value) == GYM_MISSING and isinstance(missing.value, ImportError)


def _run_episodes(policy: Any, env: Any, seed: int, episodes: int) -> list[dict[str, Any]]:
    """Each episode's last info, the policy acting on the wrist frame (and down, where it takes it)."""
    out = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed if k == 0 else None)
        done = False
        while not done:
            image = obs["pixels"]["wrist"]
            if getattr(policy, "needs_down", False):
                action = policy(image, Pose(*obs["agent_pos"][:7]).down)
            else:
                action = policy(image)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        out.append(info)
    return out


@pytest.mark.slow
def test_a_policy_has_the_same_trials_through_gymnasium_as_through_deploy(
    policy_path: Path, poses: Path, tmp_path: Path
) -> None:
    from demotape.trainer import Policy

    seed, trials = 7, 2
    config = DeployConfig(policy_path, tmp_path / "deploy", trials=trials, poses=poses, seed=seed, timeout_s=2.0)
    config = DeployConfig(**{**config.__dict__, "camera_size": 64})
    report = deploy(config)
    env = gym.make("demotape/cup-v0", poses=str(poses), trials=trials, camera_size=64, timeout_s=2.0)
    through_gym = _run_episodes(Policy.load(policy_path), env, seed, len(report["trials"]))
    env.close()
    got = [(i["pose"], i["trial"], i["is_success"], i["steps"]) for i in through_gym]
    assert got == [(t["pose"], t["trial"], t["success"], t["steps"]) for t in report["trials"]]
    np.testing.assert_allclose(
        [i["final_offset_m"] for i in through_gym], [t["final_offset_m"] for t in report["trials"]], atol=1e-3
    )
    assert {t["success"] for t in report["trials"]} == {True, False}  # the test can tell the trials apart


def test_recorded_episodes_are_deploy_sessions_an_abandoned_one_finished(tmp_path: Path) -> None:
    env = gym.make("demotape/cup-v0", camera_size=32, timeout_s=0.5, record_to=tmp_path / "eps")
    env.reset(seed=3)
    env.step(np.zeros(6))
    env.reset()  # the first episode given up on after one step
    done, steps = False, 0
    while not done:
        _, _, terminated, truncated, info = env.step(np.array([0.01, 0, 0, 0, 0, 0]))
        done, steps = terminated or truncated, steps + 1
    env.close()
    assert truncated and steps == 15 and Path(info["session"]).parent == tmp_path / "eps"
    files = sorted((tmp_path / "eps").glob("deploy-*.mcap"))
    assert len(files) == 2 and not list((tmp_path / "eps").glob("*.part"))
    ended = {}
    for path in files:
        meta = inspect_mcap(path)["metadata"]
        session, summary = meta["demotape.session"], meta["demotape.summary"]
        assert session["kind"] == "deploy" and json.loads(session["gym"])["id"] == "demotape/cup-v0"
        trial = json.loads(session["trial"])
        outcome = json.loads(summary["outcome"])
        assert session["seed"] == "3" and outcome["pose"] == trial["pose"]["name"]
        ended[trial["trial"]] = (summary["ended"], summary["frames"])
    assert ended == {0: ("interrupted", "1"), 1: ("complete", "15")}


def test_with_seed_is_episode_a_seed_picks_deploys_trial_of_the_configs_seed() -> None:
    plain = gym.make("demotape/cup-v0", camera_size=32, seed=5)
    by_seed = gym.make("demotape/cup-v0", camera_size=32, seed=5, seed_is_episode=True)
    plain.reset(seed=5)
    for k in range(1, 4):
        expected = plain.reset()
        got = by_seed.reset(seed=k)
        assert (got[1]["pose"], got[1]["trial"], got[1]["seed"]) == (expected[1]["pose"], expected[1]["trial"], 5)
        np.testing.assert_array_equal(got[0]["agent_pos"], expected[0]["agent_pos"])
    assert by_seed.unwrapped.task_description == load_task("cup").description
    plain.close()
    by_seed.close()
