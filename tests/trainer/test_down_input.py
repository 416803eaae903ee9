"""A policy that also takes which way is down in the camera's frame (`down_input`): it trains on a shard's
flange poses, refuses to run without the down vector, exports with it, and the loop's source gives it."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from demotape.recorder import RecordResult
from demotape.robot import JointState, Observation, PolicySource, Pose
from demotape.trainer import Policy, TrainConfig, TrainerError, train
from demotape.trainer.export import export_onnx, export_torchscript
from tests.trainer._tiny import tiny_config


@pytest.fixture(scope="module")
def down_policy(shard: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("down-run")
    config = tiny_config(shard, run, epochs=1, max_steps=3, rotate90=True, down_input=True, force=True)
    train(config, say=lambda line: None)
    return run / "model.pt"


def test_it_trains_and_needs_the_down_vector(down_policy: Path) -> None:
    image = np.zeros((80, 80, 3), np.uint8)
    for runtime in ("torch", "onnxruntime"):
        policy = Policy.load(down_policy, runtime=runtime)
        assert policy.needs_down and policy.meta["model"]["down_input"]
        with pytest.raises(TrainerError, match="which way is down"):
            policy(image)
        level, tilted = policy(image, [0.0, 0.0, 1.0]), policy(image, [0.3, 0.0, 0.954])
        assert level.shape == (6,) and np.isfinite(level).all()
        assert not np.allclose(level, tilted)  # the head reads it
    torch_out = Policy.load(down_policy, runtime="torch").batch([image, image], [[0, 0, 1], [0.3, 0, 0.954]])
    onnx_out = Policy.load(down_policy, runtime="onnxruntime").batch([image, image], [[0, 0, 1], [0.3, 0, 0.954]])
    np.testing.assert_allclose(onnx_out, torch_out, atol=1e-4)


def test_it_exports_with_a_down_input(down_policy: Path, tmp_path: Path) -> None:
    import onnxruntime

    report = export_onnx(down_policy, tmp_path / "p.onnx")
    assert report.max_abs_diff <= 1e-4
    session = onnxruntime.InferenceSession(str(tmp_path / "p.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["image", "down"]
    assert export_torchscript(down_policy, tmp_path / "p.pt").max_abs_diff <= 1e-4


def test_the_loop_gives_it_the_flanges_down(down_policy: Path) -> None:
    policy = Policy.load(down_policy, runtime="torch")
    seen: list[np.ndarray] = []

    def spy(image: np.ndarray, down: np.ndarray | None = None) -> np.ndarray:
        seen.append(np.asarray(down))
        return policy(image, down)

    spy.needs_down = True  # type: ignore[attr-defined]
    pose = Pose(0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0)  # the flange turned 180 degrees about x: z looks straight down
    obs = Observation(0, np.zeros((64, 64, 3), np.uint8), pose, JointState((), (), ()))
    command = PolicySource(spy).act(obs)
    np.testing.assert_allclose(seen[0], [0.0, 0.0, 1.0], atol=1e-12)  # down is the camera's own +z there
    assert command.policy is not None


def test_replay_gives_it_the_recorded_flange_poses(down_policy: Path, session: RecordResult) -> None:
    from demotape.player import PlayerError
    from demotape.player.session import load_session, run_policy

    data = load_session(session.path)
    policy = Policy.load(down_policy, runtime="torch")
    twists = run_policy(policy, data, np.arange(5))
    assert twists.shape == (5, 6) and np.isfinite(twists).all()
    assert not np.allclose(twists, run_policy(_Level(policy), data, np.arange(5)))  # the recorded tilts count
    with pytest.raises(PlayerError, match="no flange poses"):
        run_policy(policy, replace(data, ee_pose=None), np.arange(5))


SMALL = {"image_size": 32, "base_width": 8, "hidden": 16, "reduce_channels": 4, "down_input": True}  # a tiny TwistNet


class _Level:
    """The policy shown a level camera whatever the recorded pose."""

    needs_down = True

    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def batch(self, images: list[np.ndarray], downs: np.ndarray) -> np.ndarray:
        return self.policy.batch(images, np.tile([0.0, 0.0, 1.0], (len(images), 1)))


def test_a_shard_without_flange_poses_is_refused_in_one_line(toy_shard: Path) -> None:
    from demotape.dataset import DatasetError, ShardDataset

    with pytest.raises(DatasetError, match=r"rows have no flange pose, and which way is down \(down_input\)"):
        ShardDataset(toy_shard, "train", image_size=32, down=True)
    ShardDataset(toy_shard, "train", image_size=32)  # without it the shard trains as before


def test_the_linear_path_starts_at_zero() -> None:
    """`down_linear`: the down vector also reaches the twist through a 3 -> 6 map of its own, which adds
    nothing at the start: the net is the one without it, weight for weight, output for output."""
    import torch

    from demotape.trainer.config import ModelConfig
    from demotape.trainer.model import TwistNet

    torch.manual_seed(0)
    plain = TwistNet(ModelConfig(**SMALL)).eval()
    torch.manual_seed(0)
    linear = TwistNet(ModelConfig(**SMALL, down_linear=True)).eval()
    assert set(linear.state_dict()) - set(plain.state_dict()) == {"down_twist.weight", "down_twist.bias"}
    images, downs = torch.randn(4, 3, 32, 32), torch.randn(4, 3)
    with torch.no_grad():
        torch.testing.assert_close(linear(images, downs), plain(images, downs))
        linear.down_twist.weight[3, 1] = -2.0  # wx = -2 dy: the teacher's tilt command's form
        moved = linear(images, downs) - plain(images, downs)
    torch.testing.assert_close(moved[:, 3], -2.0 * downs[:, 1])
    assert moved[:, [0, 1, 2, 4, 5]].abs().max() == 0


def test_the_quadratic_terms_start_at_zero_and_need_the_linear_path() -> None:
    """`down_quadratic`: the path also takes the down vector's six products, and adds nothing at the start."""
    import torch

    from demotape.trainer.config import ModelConfig
    from demotape.trainer.model import TwistNet, down_terms

    with pytest.raises(TrainerError, match=r"^down_quadratic adds terms to the down input's linear path: it needs "):
        ModelConfig(**SMALL, down_quadratic=True)
    torch.manual_seed(0)
    plain = TwistNet(ModelConfig(**SMALL)).eval()
    torch.manual_seed(0)
    quadratic = TwistNet(ModelConfig(**SMALL, down_linear=True, down_quadratic=True)).eval()
    assert quadratic.down_twist.weight.shape == (6, 9)
    images, downs = torch.randn(4, 3, 32, 32), torch.randn(4, 3)
    x, y, z = downs.T
    torch.testing.assert_close(down_terms(downs), torch.stack([x, y, z, x * x, y * y, z * z, x * y, x * z, y * z], 1))
    with torch.no_grad():
        torch.testing.assert_close(quadratic(images, downs), plain(images, downs))
        quadratic.down_twist.weight[4, 7] = 3.0  # wy = 3 x z: a level view's pitch correction's form
        moved = quadratic(images, downs) - plain(images, downs)
    torch.testing.assert_close(moved[:, 4], 3.0 * x * z)


def test_training_starts_the_linear_path_at_the_least_squares_fit(shard: Path) -> None:
    """On the recorded teacher's demos the tilt command is about linear in which way is down: the fit over
    every view the training split shows (quarter turns and flips) explains most of wx and wy, with the signs
    of the teacher's controller (wx = -g dy, wy = g dx), and is as symmetric as the views are."""
    import torch

    from demotape.dataset import Shard, ShardDataset
    from demotape.trainer.model import TwistNet
    from demotape.trainer.train import _fit_down_twist, target_scale

    config = tiny_config(shard, Path("unused"), down_input=True, down_linear=True)
    scale = target_scale(Shard(shard).manifest["twist"]["std"], "group")  # wx and wy on one scale, as turns need
    ds = ShardDataset(shard, "train", 32, twist_std=scale, rotate90=True, mirror=True, down=True)
    assert len(ds.down_pairs()[0]) == 8 * len(ds)
    net = TwistNet(config.model_config())
    heard: list[str] = []
    _fit_down_twist(net, ds, heard.append)
    r2 = {part.split()[0]: float(part.split()[1]) for part in heard[0].split("R^2 ")[1].split(", ")}
    assert r2["wx"] > 0.3 and r2["wy"] > 0.3, heard
    w = net.down_twist.weight.detach()
    assert w[3, 1] < -1 and w[4, 0] > 1  # the teacher's tilt command's signs
    torch.testing.assert_close(w[3, 1], -w[4, 0])  # the quarter turns make the fit turn with the image
    assert abs(w[3, 0]) < 1e-4 and abs(w[4, 1]) < 1e-4
    with pytest.raises(Exception, match="down=True"):
        ShardDataset(shard, "train", 32).down_pairs()
    quadratic = TwistNet(replace(config, down_quadratic=True).model_config())
    _fit_down_twist(quadratic, ds, heard.append)
    assert "which way is down and its products" in heard[1]
    r2_quadratic = {part.split()[0]: float(part.split()[1]) for part in heard[1].split("R^2 ")[1].split(", ")}
    assert all(r2_quadratic[axis] >= r2[axis] - 0.005 for axis in r2), heard  # the linear terms are among its terms


@pytest.mark.parametrize("quadratic", [False, True], ids=["linear", "quadratic"])
def test_the_linear_path_needs_the_down_input_and_exports(quadratic: bool, shard: Path, tmp_path: Path) -> None:
    import onnxruntime

    with pytest.raises(TrainerError, match=r"down_linear is a path for the down input: it needs down_input"):
        TrainConfig(shard, tmp_path / "x", down_linear=True)
    paths = {"down_input": True, "down_linear": True, "down_quadratic": quadratic}
    config = tiny_config(shard, tmp_path / "run", epochs=1, max_steps=3, force=True, **paths)
    train(config, say=lambda line: None)
    policy = Policy.load(tmp_path / "run" / "model.pt", runtime="torch")
    assert policy.meta["model"]["down_linear"] and policy.needs_down
    assert policy.meta["model"]["down_quadratic"] is quadratic
    weight = policy.model.net.down_twist.weight.detach().numpy()
    assert weight.shape == (6, 9 if quadratic else 3)
    assert np.abs(weight).max() > 0  # three steps moved it off zero: it trains with the rest
    report = export_onnx(tmp_path / "run" / "model.pt", tmp_path / "p.onnx")
    assert report.max_abs_diff <= 1e-4
    session = onnxruntime.InferenceSession(str(tmp_path / "p.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["image", "down"]
