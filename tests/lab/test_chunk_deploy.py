"""A chunk policy deployed: the runner's input from a real sim observation, its calls per tick under either
execution, tiny trained policies deployed through `deploy` in the push task's sim with both executions, and what
a regressor's deployment refuses or keeps as it was."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from demotape.dataset import SliceConfig, slice_sessions
from demotape.lab import DeployConfig, LabError, deploy
from demotape.lab._policy import check_family, policy_info, trial_policy
from demotape.recorder.info import inspect_mcap
from demotape.robot import Observation, PolicySource, SimConfig, SimRobot, Twist, load_task
from demotape.trainer import ChunkRunner, OpenLoop, Policy, PolicyInput, TemporalEnsemble, train
from demotape.trainer._chunk_feeds import chunk_arrays
from tests._tasks import session_keys
from tests.trainer._chunk_shard import write_chunk_session
from tests.trainer._tiny import tiny_config

POSE = """
[[pose]]
name = "near"
offset = [0.02, 0.0, 0.0]
"""


@pytest.fixture(scope="module")
def chunk_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny chunk policy of the push task's sensors (wrist and scene cameras, the wrench, the pose; no
    gripper), one epoch on the toy chunk session labelled as the push task: it runs, it need not push."""
    tmp = tmp_path_factory.mktemp("push-chunk")
    session = write_chunk_session(tmp / "chunk.mcap", gripper=False, metadata=session_keys(load_task("push")))
    (summary,) = slice_sessions(SliceConfig((session,), tmp, (1.0,), name="push-chunk"), warn=lambda line: None)
    out = tmp / "run"
    train(tiny_config(summary.path, out, epochs=1, policy="chunk", chunk=5, wrench_history=3, workers=0))
    return out / "model.pt"


@pytest.fixture(scope="module")
def observations() -> list[Observation]:
    """Ticks 1 to 4 of the push task's sim, the arm still: every camera, the pose, the wrench samples (tick 0
    has none: no physics step yet)."""
    with SimRobot(SimConfig(camera_width=64, camera_height=64), start_ns=0, task=load_task("push")) as sim:
        seen = []
        for _ in range(5):
            seen.append(sim.observe())
            sim.command(Twist())
        assert seen[0].latest_wrench is None and all(o.latest_wrench is not None for o in seen[1:])
        return seen


class _Counting:
    """A stand-in chunk policy: K x 6 rows of the tick it was asked at, and the ticks it was asked."""

    wrench_history = 3

    def __init__(self, chunk: int = 8) -> None:
        self.chunk, self.asked, self.inputs = chunk, 0, []  # type: list[PolicyInput]
        self.ticks: list[int] = []

    def act(self, inputs: PolicyInput) -> np.ndarray:
        self.ticks.append(self.asked)
        self.inputs.append(inputs)
        return np.full((self.chunk, 6), float(len(self.ticks)))


def test_the_runner_builds_the_policy_input_of_a_sim_observation(
    observations: list[Observation], chunk_policy: Path
) -> None:
    fake = _Counting()
    runner = ChunkRunner(fake, OpenLoop(1))
    assert runner.observe(observations[0]).tolist() == [0.0] * 6 and runner.waited == 1  # no wrench yet: still
    for obs in observations[1:3]:
        runner.observe(obs)
    first, second = fake.inputs
    obs = observations[2]
    assert set(second.images) == {"wrist", "scene"} and second.images["wrist"] is obs.image
    assert second.images["scene"] is obs.cameras["scene"].image
    assert second.pose == pytest.approx([*obs.ee_pose.position, *obs.ee_pose.quat_xyzw])  # x y z, qx qy qz qw
    assert second.gripper_opening is None  # the pusher has no gripper
    readings = [o.latest_wrench.as_array() for o in observations[1:3]]  # type: ignore[union-attr]
    np.testing.assert_array_equal(first.wrench, readings[:1])
    np.testing.assert_array_equal(second.wrench, readings)  # oldest first
    policy = Policy.load(chunk_policy)
    rows = chunk_arrays(policy.config, second, lambda im: policy._resized([im])[0]).wrenches[0]  # type: ignore[attr-defined]
    np.testing.assert_allclose(rows, [readings[0], readings[0], readings[1]], rtol=1e-6)  # the first repeated


@pytest.mark.parametrize(
    ("execution", "asked"),
    [(OpenLoop(5), [0, 5, 10]), (OpenLoop(1), list(range(12))), (TemporalEnsemble(), list(range(12)))],
)
def test_the_runner_asks_the_policy_on_the_ticks_its_execution_wants(
    observations: list[Observation], execution: OpenLoop | TemporalEnsemble, asked: list[int]
) -> None:
    fake = _Counting()
    runner = ChunkRunner(fake, execution)
    for tick in range(12):
        fake.asked = tick
        runner.observe(observations[1 + tick % 4])
    assert fake.ticks == asked and runner.calls == len(asked)
    runner.reset()
    fake.asked = 99
    runner.observe(observations[1])  # a new trial's tick 0 asks again, whatever the last chunk covered
    assert fake.ticks[-1] == 99 and runner.calls == 1


def test_open_loop_runs_each_chunk_row_by_row_and_the_ensemble_averages(observations: list[Observation]) -> None:
    class Ramp:
        wrench_history = 0

        def __init__(self) -> None:
            self.n = 0

        def act(self, inputs: PolicyInput) -> np.ndarray:
            self.n += 1
            return np.arange(4, dtype=float)[:, None] * np.ones(6) + 10 * self.n

    obs = observations[1]
    loop = ChunkRunner(Ramp(), OpenLoop(3))
    assert [loop.observe(obs)[0] for _ in range(4)] == [10, 11, 12, 20]
    ensemble = ChunkRunner(Ramp(), TemporalEnsemble(m=0.0))
    assert [ensemble.observe(obs)[0] for _ in range(2)] == [10, pytest.approx((11 + 20) / 2)]


@pytest.mark.parametrize("execution", ["ensemble", "open-loop"])
def test_a_chunk_policy_deploys_in_the_push_sim_with_either_execution(
    chunk_policy: Path, tmp_path: Path, execution: str
) -> None:
    poses = tmp_path / "poses.toml"
    poses.write_text(POSE)
    config = DeployConfig(chunk_policy, tmp_path / "out", trials=1, poses=poses, timeout_s=0.4, camera_size=64,
                          chunk_execution=execution)  # fmt: skip
    report = deploy(config)
    (trial,) = report["trials"]
    assert trial["steps"] == 12 and trial["nonfinite_outputs"] == 0 and isinstance(trial["success"], bool)
    settings = {"ensemble": {"ensemble_m": 0.01}, "open-loop": {"open_loop_steps": 10}}[execution]
    assert report["config"]["chunk_execution"] == execution and settings.items() <= report["config"].items()
    info = inspect_mcap(trial["path"])
    assert info["topics"]["/policy/twist"]["count"] == trial["steps"]
    assert "/camera/scene/image/compressed" in info["topics"] and "/wrench" in info["topics"]
    meta = info["metadata"]["demotape.session"]
    policy = json.loads(meta["policy"])
    assert policy["family"] == "chunk" and policy["chunk"] == 5 and policy["execution"] == execution
    assert policy["cameras"] == ["wrist", "scene"]
    assert json.loads(meta["deploy_config"])["chunk_execution"] == execution


def test_chunk_execution_fields_are_validated_by_name() -> None:
    with pytest.raises(LabError, match="chunk_execution must be one of ensemble, open-loop"):
        DeployConfig(Path("p.pt"), Path("out"), chunk_execution="closed")
    with pytest.raises(LabError, match="open_loop_steps must be >= 1"):
        DeployConfig(Path("p.pt"), Path("out"), chunk_execution="open-loop", open_loop_steps=0)
    with pytest.raises(LabError, match="open_loop_steps is open-loop execution's"):
        DeployConfig(Path("p.pt"), Path("out"), open_loop_steps=4)
    with pytest.raises(LabError, match="ensemble_m is temporal ensembling's"):
        DeployConfig(Path("p.pt"), Path("out"), chunk_execution="open-loop", ensemble_m=0.1)
    with pytest.raises(LabError, match="ensemble_m must be a finite number"):
        DeployConfig(Path("p.pt"), Path("out"), ensemble_m=float("nan"))
    plain = DeployConfig(Path("p.pt"), Path("out")).to_dict()
    assert not {"chunk_execution", "open_loop_steps", "ensemble_m"} & set(plain)  # a regressor's reads as before


def test_a_regressor_refuses_chunk_settings_and_runs_as_it_did() -> None:
    class Regressor:
        family = "regressor"

        def __init__(self) -> None:
            self.meta: dict[str, object] = {}

        def __call__(self, image: np.ndarray) -> np.ndarray:
            return np.zeros(6)

    regressor = Regressor()
    config = DeployConfig(Path("p.pt"), Path("out"))
    check_family(config, regressor)
    assert trial_policy(config, regressor) is regressor  # the image-to-twist call, no adapter
    assert "family" not in policy_info(config, regressor)
    with pytest.raises(LabError, match="is a regressor"):
        check_family(DeployConfig(Path("p.pt"), Path("out"), chunk_execution="ensemble"), regressor)


def test_a_policy_source_resets_an_observation_policy_and_clips_its_gripper(observations: list[Observation]) -> None:
    class Grip:
        resets = 0

        def observe(self, obs: Observation) -> np.ndarray:
            return np.array([0.01, 0, 0, 0, 0, 0, 1.7])

        def reset(self) -> None:
            self.resets += 1

    grip = Grip()
    command = PolicySource(grip).act(observations[0])
    assert grip.resets == 1 and command.gripper == 1.0 and command.policy.vx == pytest.approx(0.01)
