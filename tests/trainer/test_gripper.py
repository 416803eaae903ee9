"""The regressor's gripper output (docs/trainer.md, "The gripper"): a shard with a `gripper` column trains a
7-output model whose command follows the image; the Policy, its exports, ensembles and the loop's policy source
carry it to the arm; a shard without one trains exactly as before."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from demotape.dataset import DatasetError, ShardDataset
from demotape.robot import JointState, Observation, PolicySource, Pose, Twist
from demotape.trainer import Policy, checkpoint, train
from demotape.trainer.config import ModelConfig
from demotape.trainer.model import TwistNet
from tests.trainer._tiny import tiny_config

LIGHT, DARK = 150, 60  # the toy shard's backgrounds: closed on a light one, open on a dark one


def _image(background: int, position: float = 0.5) -> np.ndarray:
    """A toy frame as `write_toy_session` draws it: the square at `position`, on `background`."""
    image = np.full((64, 64, 3), background, np.uint8)
    col = int(position * 52)
    image[26:38, col : col + 12] = 255
    return image


SAID: list[str] = []  # what the gripper run said


@pytest.fixture(scope="module")
def grip_run(grip_shard: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny run on the gripper shard, long enough to tell light from dark (measured: validation accuracy 0.5, all
    one side, for 2 epochs, then 1.0 from the 3rd; cross-entropy 0.045 after the 4th; the policy's command
    0.85-0.94 on light, at most 0.007 on dark)."""
    out = tmp_path_factory.mktemp("grip-run") / "run"
    train(tiny_config(grip_shard, out, epochs=4, lr=6e-3, workers=0), say=SAID.append)
    return out


def test_a_gripper_shard_trains_a_seven_output_model_that_tells_open_from_closed(grip_run: Path) -> None:
    assert "grip-1 has a gripper: the model gets a 7th output, the gripper command (cross-entropy)" in SAID
    saved = checkpoint.load(grip_run / "model.pt")
    assert saved["model"]["gripper"] is True
    assert saved["state_dict"]["head.4.weight"].shape == (7, 32)  # the hidden layer's 32 units -> 6 + 1
    rows = list((grip_run / "metrics.csv").read_text().splitlines())
    header, last = rows[0].split(","), dict(zip(rows[0].split(","), rows[-1].split(","), strict=True))
    assert {"val_gripper_bce", "val_gripper_accuracy"} <= set(header)
    assert float(last["val_gripper_accuracy"]) >= 0.9  # chance: about 0.5 (the backgrounds are drawn 50:50)
    assert float(last["val_gripper_bce"]) < 0.35  # chance: ln 2 = 0.69
    policy = Policy.load(grip_run / "model.pt", runtime="torch")
    assert policy.has_gripper and policy.outputs == 7
    light = np.array([policy(_image(LIGHT, p))[6] for p in (0.1, 0.5, 0.9)])
    dark = np.array([policy(_image(DARK, p))[6] for p in (0.1, 0.5, 0.9)])
    assert (light > 0.7).all() and (dark < 0.3).all(), (light, dark)
    batch = policy.batch([_image(LIGHT), _image(DARK)])
    assert batch.shape == (2, 7) and ((batch[:, 6] >= 0) & (batch[:, 6] <= 1)).all()
    assert policy.batch([]).shape == (0, 7)


# The model dict a checkpoint held before the gripper output (ea59f0c): a cup run's is the same, so a demotape
# from before it reads the checkpoint.
CUP_MODEL_KEYS = [
    "arch",
    "base_width",
    "down_input",
    "down_linear",
    "down_quadratic",
    "dropout",
    "hidden",
    "image_size",
    "input_norm",
    "output_stride",
    "reduce_channels",
]


def test_a_cup_run_is_what_it_was_before_the_gripper_output(toy_shard: Path, tmp_path: Path) -> None:
    """Measured at ea59f0c (before the gripper output) with the same settings: the model dict's keys, the
    parameter count, and the first batch's loss and the validation loss after one step (within 1e-5: losses
    through torch differ in the last digits between CPUs; on one host they were equal to the last digit)."""
    config = tiny_config(toy_shard, tmp_path / "run", epochs=1, max_steps=1, workers=0)
    said: list[str] = []
    result = train(config, say=said.append)
    assert not [line for line in said if "gripper" in line]
    assert result.metrics[0]["train_loss"] == pytest.approx(0.23728245496749878, rel=1e-5)
    assert result.metrics[0]["val_loss"] == pytest.approx(0.33476450413833425, rel=1e-5)
    assert not [k for k in result.metrics[0] if "gripper" in k]
    saved = checkpoint.load(tmp_path / "run" / "model.pt")
    assert sorted(saved["model"]) == CUP_MODEL_KEYS
    assert saved["state_dict"]["head.4.weight"].shape == (6, 32)
    assert sum(p.numel() for p in TwistNet(config.model_config()).parameters()) == 178494
    policy = Policy.load(tmp_path / "run" / "model.pt", runtime="torch")
    assert not policy.has_gripper and policy(_image(DARK)).shape == (6,)


def test_the_gripper_label_is_the_recorded_command_under_every_view(grip_shard: Path) -> None:
    """Quarter turns and flips change the twist, never the grasp: the 7th target is the row's command as is."""
    plain = ShardDataset(grip_shard, "train", 64, gripper=True)
    views = ShardDataset(grip_shard, "train", 64, gripper=True, rotate90=True, mirror=True, seed=3)
    assert plain.grippers is not None and set(np.unique(plain.grippers)) == {0.0, 1.0}
    rows = np.arange(len(plain), dtype=np.int64)
    drawn = views.views(rows)
    assert drawn.turns.any() and drawn.flips.any()
    turned = views.targets(rows, drawn.turns, drawn.flips)
    assert turned.shape == (len(rows), 7)
    np.testing.assert_array_equal(turned[:, 6], plain.grippers)
    assert not np.allclose(turned[:, :6], plain.targets(rows, np.zeros(len(rows), np.int64))[:, :6])
    _, targets = plain.__getitems__([0, 1, 2])
    np.testing.assert_array_equal(targets[:, 6].numpy(), plain.grippers[:3])
    assert ShardDataset(grip_shard, "train", 64).targets(rows, drawn.turns).shape == (len(rows), 6)


def test_a_gripper_label_is_refused_where_there_is_none(toy_shard: Path, grip_shard: Path) -> None:
    with pytest.raises(DatasetError, match=r"has no 'gripper' column \(a session with a gripper gives one\)"):
        ShardDataset(toy_shard, gripper=True)
    with pytest.raises(DatasetError, match="with cameras or state the action has it"):
        ShardDataset(grip_shard, gripper=True, state=True)


def test_exports_carry_the_gripper_command(grip_run: Path, tmp_path: Path) -> None:
    import onnxruntime

    from demotape.trainer.export import export_onnx, export_torchscript

    policy = Policy.load(grip_run / "model.pt", runtime="torch")
    report = export_onnx(grip_run / "model.pt", tmp_path / "p.onnx")
    x = torch.randn(3, 3, 64, 64)
    session = onnxruntime.InferenceSession(str(report.path), providers=["CPUExecutionProvider"])
    assert [o.name for o in session.get_outputs()] == ["action"]
    got = session.run(["action"], {"image": x.numpy()})[0]
    want = policy.model(x).detach().numpy()
    assert got.shape == (3, 7)
    np.testing.assert_allclose(got, want, atol=1e-4)
    assert "then gripper" in session.get_modelmeta().custom_metadata_map["demotape.output"]
    traced = torch.jit.load(str(export_torchscript(grip_run / "model.pt", tmp_path / "p.ts").path))
    torch.testing.assert_close(traced(x), policy.model(x), atol=1e-4, rtol=0)
    onnx_policy = Policy.load(grip_run / "model.pt", runtime="onnxruntime")
    frames = [_image(LIGHT), _image(DARK, 0.2)]
    np.testing.assert_allclose(onnx_policy.batch(frames), policy.batch(frames), atol=1e-4)


def test_an_ensemble_averages_the_gripper_command(grip_run: Path, tmp_path: Path) -> None:
    from demotape.trainer import make_ensemble

    data = checkpoint.load(grip_run / "model.pt")
    head = data["state_dict"]["head.4.bias"]
    data["state_dict"]["head.4.bias"] = head + torch.tensor([0.0] * 6 + [-3.0])  # a member less sure of "closed"
    other = tmp_path / "other.pt"
    checkpoint.save(other, {k: v for k, v in data.items() if k not in ("format_version", "kind")})
    pair = Policy.load(make_ensemble([grip_run / "model.pt", other], tmp_path / "pair.pt"), runtime="torch")
    frames = [_image(LIGHT), _image(DARK)]
    members = [Policy.load(p, runtime="torch").batch(frames) for p in (grip_run / "model.pt", other)]
    assert members[0][0, 6] - members[1][0, 6] > 0.1  # on the light frame, where the first says closed
    got = pair.batch(frames)
    assert got.shape == (2, 7)
    np.testing.assert_allclose(got, (members[0] + members[1]) / 2, atol=1e-5)


def _observation(image: np.ndarray) -> Observation:
    return Observation(0, image, Pose(0.45, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0), JointState((), (), ()))


class _Fixed:
    """A policy function that gives the same output for every image."""

    def __init__(self, out: list[float]) -> None:
        self.out = np.array(out)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return self.out


def test_policy_source_gives_the_gripper_command_of_a_trained_policy(grip_run: Path) -> None:
    """The trained Policy through the loop's source (fixed outputs: tests/robot/test_policy_source.py)."""
    source = PolicySource(Policy.load(grip_run / "model.pt", runtime="torch"))
    closed, opened = source.act(_observation(_image(LIGHT))), source.act(_observation(_image(DARK)))
    assert closed.gripper is not None and closed.gripper > 0.8
    assert opened.gripper is not None and opened.gripper < 0.2
    assert isinstance(closed.policy, Twist) and source.nonfinite == 0


def test_the_deploy_loop_closes_the_sims_gripper_on_the_policys_command(tmp_path: Path) -> None:
    """A policy that says "closed" through the real loop and the dynamic grip task's sim: the loop records the
    command each tick and hands it to the sim, whose fingers close."""
    from demotape.recorder.loop import LoopConfig
    from demotape.recorder.plan import SessionPlan, task_workspace
    from demotape.robot import SimConfig, SimRobot, load_task
    from tests._mcap import read_topics

    task = replace(load_task(Path(__file__).resolve().parents[2] / "examples" / "tasks" / "grip.toml"), cameras=())
    workspace = task_workspace(task, None)
    config = SimConfig(camera_width=64, camera_height=64)
    source = PolicySource(_Fixed([0, 0, 0, 0, 0, 0, 1.0]))
    with SimRobot(config, start_ns=time.time_ns(), task=task) as sim:
        for _ in range(15):  # the fingers start where their joints' zero is and open to the start command (open)
            sim.command(Twist())
        opening = sim.observe().gripper
        plan = SessionPlan.new(tmp_path, "deploy").for_sim(sim, workspace, 0)
        done = plan.run(sim, source, workspace, LoopConfig(30, intervention=True))
        closed = sim.observe().gripper
    assert opening is not None and closed is not None and opening > 0.05 and closed < 0.01, (opening, closed)
    messages = read_topics(done.path)
    assert [m.data for _, m in messages["/gripper/command"]] == [1.0] * 30


def test_the_down_path_adds_onto_the_twist_and_never_the_gripper_logit() -> None:
    config = ModelConfig(image_size=64, base_width=8, hidden=32, reduce_channels=8, down_input=True, gripper=True)
    plain = TwistNet(config).eval()
    linear = TwistNet(replace(config, down_linear=True)).eval()
    linear.load_state_dict(plain.state_dict(), strict=False)  # the same net, and a down path of its own
    with torch.no_grad():
        linear.down_twist.weight.fill_(0.5)
    x, down = torch.randn(2, 3, 64, 64), torch.tensor([[0.0, 0.0, 1.0], [0.3, 0.0, 0.954]])
    with torch.no_grad():
        want, got = plain(x, down), linear(x, down)
    assert got.shape == (2, 7)
    torch.testing.assert_close(got[:, 6], want[:, 6], rtol=0, atol=0)
    torch.testing.assert_close(got[:, :6], want[:, :6] + linear.down_twist(down), rtol=0, atol=1e-6)
