"""The chunk policy (`TrainConfig.policy = "chunk"`): its net's shapes, a tiny run that learns, its checkpoint, the
Policy's `act` in torch and ONNX Runtime, the ONNX export, what is refused; and the regressor as it was."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from demotape.trainer import (
    RECIPES,
    ChunkModelConfig,
    ChunkNet,
    ChunkPolicy,
    Policy,
    PolicyInput,
    TrainConfig,
    TrainerError,
    checkpoint,
    train,
)
from tests.trainer._tiny import tiny_config

SAID: list[str] = []
CHUNK = dict(policy="chunk", chunk=5, wrench_history=3, workers=0, cache_images=True)


@pytest.fixture(scope="module")
def chunk_run(chunk_shard: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny chunk run: 6 epochs of 7 steps (measured: training loss 0.99 -> 0.47, validation 0.89 -> 0.66)."""
    out = tmp_path_factory.mktemp("chunk-run") / "run"
    train(tiny_config(chunk_shard, out, epochs=6, **CHUNK), say=SAID.append)
    return out


def _input(size: int = 224) -> PolicyInput:
    images = {"wrist": np.full((size, size, 3), 60, np.uint8), "scene": np.full((100, 120, 3), 90, np.uint8)}
    return PolicyInput(images, (0.41, 0.03, 0.3, 1.0, 0.0, 0.0, 0.0), 0.05, np.zeros((2, 6)))


@pytest.mark.parametrize("shared", [True, False])
def test_a_chunk_net_maps_every_camera_the_state_and_the_wrench_to_k_actions(shared: bool) -> None:
    config = ChunkModelConfig(("wrist", "scene"), chunk=4, state_dim=10, wrench_history=3, gripper=True,
                              shared_trunk=shared, image_size=64, base_width=8, hidden=16)  # fmt: skip
    net = ChunkNet(config).eval()
    assert len(net.trunks) == (1 if shared else 2)
    out = net(torch.randn(2, 2, 3, 64, 64), torch.randn(2, 10), torch.randn(2, 3, 6))
    assert tuple(out.shape) == (2, 4, 7)
    blind = ChunkNet(replace(config, state_dim=0, wrench_history=0, gripper=False)).eval()
    assert blind.sensors is None
    assert tuple(blind(torch.randn(1, 2, 3, 64, 64), torch.zeros(1, 0), torch.zeros(1, 0, 6)).shape) == (1, 4, 6)


def test_a_tiny_chunk_run_lowers_its_loss_and_says_what_it_reads(chunk_run: Path) -> None:
    assert (
        "chunk policy: cameras wrist, scene, the state, 3 ticks of wrench; the next 5 actions with the gripper command"
        in SAID
    )
    rows = (chunk_run / "metrics.csv").read_text().splitlines()
    metrics = [dict(zip(rows[0].split(","), r.split(","), strict=True)) for r in rows[1:]]
    assert float(metrics[-1]["train_loss"]) < 0.7 * float(metrics[0]["train_loss"])
    assert min(float(m["val_loss"]) for m in metrics) < float(metrics[0]["val_loss"])
    assert {"val_gripper_bce", "val_gripper_accuracy", "val_mae_vx"} <= set(rows[0].split(","))


def test_the_checkpoint_records_the_family_its_inputs_and_their_statistics(chunk_run: Path) -> None:
    saved = checkpoint.load(chunk_run / "model.pt")
    assert saved["policy"] == "chunk" and saved["train"]["policy"] == "chunk"
    assert saved["model"]["cameras"] == ["wrist", "scene"] and saved["model"]["chunk"] == 5
    inputs = saved["chunk_inputs"]
    assert inputs["state_names"][-1] == "gripper_opening" and inputs["wrench_history"] == 3
    assert inputs["actions"] == ["vx", "vy", "vz", "wx", "wy", "wz", "gripper"]
    np.testing.assert_allclose(saved["state_dict"]["net.wrench_std"] if "net.wrench_std" in saved["state_dict"]
                               else saved["state_dict"]["wrench_std"], inputs["wrench_std"], rtol=1e-6)  # fmt: skip
    assert inputs["wrench_mean"][2] == pytest.approx(-2.0)  # fz: -4 N for half of every demo


def test_the_policy_acts_on_a_policy_input_in_torch_and_onnx_runtime_alike(chunk_run: Path) -> None:
    torch_policy = Policy.load(chunk_run / "model.pt", runtime="torch")
    onnx_policy = Policy.load(chunk_run / "model.pt", runtime="onnxruntime")
    assert isinstance(torch_policy, ChunkPolicy) and torch_policy.family == "chunk"
    assert torch_policy.chunk == 5 and torch_policy.cameras == ("wrist", "scene") and torch_policy.wrench_history == 3
    a = torch_policy.act(_input())
    assert a.shape == (5, 7) and ((a[:, 6] >= 0) & (a[:, 6] <= 1)).all()
    np.testing.assert_allclose(onnx_policy.act(_input()), a, atol=1e-4)
    longer = replace(_input(), wrench=np.zeros((9, 6)))  # the last 3 rows are read
    np.testing.assert_allclose(torch_policy.act(longer), a, atol=1e-6)
    with pytest.raises(TrainerError, match="lacks scene"):
        torch_policy.act(PolicyInput({"wrist": np.zeros((64, 64, 3), np.uint8)}, _input().pose, 0.05, np.zeros((3, 6))))
    with pytest.raises(TrainerError, match="wrench"):
        torch_policy.act(replace(_input(), wrench=None))
    with pytest.raises(TrainerError, match=r"call policy.act\(PolicyInput\)"):
        torch_policy(np.zeros((64, 64, 3), np.uint8))


def test_the_onnx_export_has_named_inputs_and_agrees_with_torch(chunk_run: Path, tmp_path: Path) -> None:
    import onnxruntime

    from demotape.trainer._chunk_feeds import NamedFeeds, example_feeds
    from demotape.trainer.export import export_onnx

    report = export_onnx(chunk_run / "model.pt", tmp_path / "chunk.onnx")
    assert report.max_abs_diff <= 1e-4
    session = onnxruntime.InferenceSession(str(report.path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["image_wrist", "image_scene", "state", "wrench"]
    assert [o.name for o in session.get_outputs()] == ["action"]
    policy = Policy.load(chunk_run / "model.pt", runtime="torch")
    assert isinstance(policy, ChunkPolicy)
    feeds = example_feeds(policy.config, 3, uint8=False, seed=5)
    got = session.run(["action"], {i.name: f.numpy() for i, f in zip(session.get_inputs(), feeds, strict=True)})[0]
    with torch.inference_mode():
        want = NamedFeeds(policy.model, policy.config, uint8=False).eval()(*feeds).numpy()
    assert got.shape == (3, 5, 7)
    np.testing.assert_allclose(got, want, atol=1e-4)
    meta = session.get_modelmeta().custom_metadata_map
    assert (
        meta["demotape.policy"] == "chunk"
        and meta["demotape.cameras"] == "wrist,scene"
        and meta["demotape.chunk"] == "5"
    )


def test_the_regressors_act_is_a_chunk_of_one(toy_shard: Path, tmp_path: Path) -> None:
    train(tiny_config(toy_shard, tmp_path / "run", epochs=1, max_steps=1, workers=0), say=lambda line: None)
    policy = Policy.load(tmp_path / "run" / "model.pt", runtime="torch")
    image = np.full((64, 64, 3), 60, np.uint8)
    assert policy.family == "regressor" and policy.chunk == 1
    np.testing.assert_array_equal(policy.act(PolicyInput({"wrist": image})), policy(image)[None])
    with pytest.raises(TrainerError, match="reads the wrist camera"):
        policy.act(PolicyInput({"scene": image}))


def test_a_regressor_run_is_what_it_was_before_the_chunk_policy(toy_shard: Path, tmp_path: Path) -> None:
    """Measured at 70f6f35 (before the chunk policy) with these settings on this host: the losses, the keys of the
    checkpoint and of its `train` record (its `train` dict names no chunk field); the state dict's sha256 was
    equal there and here too (afb99db8...), not asserted: torch's kernels differ in the last bits between CPUs."""
    result = train(tiny_config(toy_shard, tmp_path / "run", epochs=2, max_steps=3, workers=0), say=lambda line: None)
    losses = [m[k] for m in result.metrics for k in ("train_loss", "val_loss")]
    want = [0.34196482102076214, 0.2668943758364077, 0.30118318895498913, 0.20688490220058112]
    assert losses == pytest.approx(want, rel=1e-5)
    saved = checkpoint.load(tmp_path / "run" / "model.pt")
    assert "policy" not in saved and "chunk_inputs" not in saved
    assert not {"policy", "chunk", "cameras", "state_input", "wrench_input", "wrench_history", "shared_trunk"} & set(
        saved["train"]
    )
    assert len(saved["train"]) == 33
    fast = RECIPES["fast"].train_config(toy_shard, tmp_path / "x")
    assert "policy" not in fast.from_recipe and "policy" not in RECIPES["fast"].to_dict()


def test_nonsense_is_refused_naming_the_field(chunk_shard: Path, toy_shard: Path, tmp_path: Path) -> None:
    with pytest.raises(
        TrainerError, match=r"TrainConfig.chunk is a setting of the chunk policy: it needs policy='chunk'"
    ):
        TrainConfig(toy_shard, tmp_path, chunk=10)
    with pytest.raises(TrainerError, match=r"TrainConfig.policy must be one of regressor, chunk"):
        TrainConfig(toy_shard, tmp_path, policy="act")
    with pytest.raises(TrainerError, match=r"TrainConfig.rotate90 turns or reads the wrist view alone"):
        TrainConfig(toy_shard, tmp_path, policy="chunk", rotate90=True)
    with pytest.raises(TrainerError, match=r"TrainConfig.chunk must be >= 1"):
        TrainConfig(toy_shard, tmp_path, policy="chunk", chunk=0)
    with pytest.raises(TrainerError, match=r"TrainConfig.cameras must be 'all' or camera names"):
        TrainConfig(toy_shard, tmp_path, policy="chunk", cameras=("wrist", "wrist"))
    config = tiny_config(chunk_shard, tmp_path / "a", **{**CHUNK, "cameras": ("wrist", "side")})
    with pytest.raises(TrainerError, match="asks for side, which chunk-1 does not have; it has: wrist, scene"):
        train(config, say=lambda line: None)
    with pytest.raises(TrainerError, match=r"wrench_input: toy-1 has no wrench columns \(its sensors: cameras wrist\)"):
        train(tiny_config(toy_shard, tmp_path / "b", **{**CHUNK, "wrench_input": True}), say=lambda line: None)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_the_chunk_recipe_turns_off_nothing_and_the_fast_recipes_views_are_turned_off(
    chunk_shard: Path, tmp_path: Path
) -> None:
    said: list[str] = []
    tiny = dict(epochs=1, image_size=64, base_width=8, hidden=16, max_steps=1, precision="fp32", workers=0, chunk=3)
    config = RECIPES["fast"].train_config(chunk_shard, tmp_path / "run", policy="chunk", **tiny)
    train(config, say=said.append)
    assert any(line.startswith("rotate90, mirror off (the recipe's)") for line in said), said
    assert checkpoint.load(tmp_path / "run" / "model.pt")["adapted"].keys() == {"rotate90", "mirror"}
    assert RECIPES["chunk"].train_config(chunk_shard, tmp_path / "c").policy == "chunk"
