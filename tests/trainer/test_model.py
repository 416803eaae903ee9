"""The model: torchvision-compatible trunk names, pretrained loading, shapes; the Policy API; export parity."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from demotape.trainer import (
    ModelConfig,
    Policy,
    ResNet,
    TrainConfig,
    TrainerError,
    TwistNet,
    export_onnx,
    export_torchscript,
    load_torchvision_weights,
    train,
)


def torchvision_resnet18_layout() -> dict[str, tuple[int, ...]]:
    """torchvision.models.resnet18's state-dict keys and shapes, written out independently of our code."""
    keys: dict[str, tuple[int, ...]] = {"conv1.weight": (64, 3, 7, 7)}

    def bn(prefix: str, c: int) -> None:
        for name in ("weight", "bias", "running_mean", "running_var"):
            keys[f"{prefix}.{name}"] = (c,)
        keys[f"{prefix}.num_batches_tracked"] = ()

    bn("bn1", 64)
    inplanes = 64
    for layer, planes in enumerate((64, 128, 256, 512), start=1):
        for block in range(2):
            p = f"layer{layer}.{block}"
            cin = inplanes if block == 0 else planes
            keys[f"{p}.conv1.weight"] = (planes, cin, 3, 3)
            bn(f"{p}.bn1", planes)
            keys[f"{p}.conv2.weight"] = (planes, planes, 3, 3)
            bn(f"{p}.bn2", planes)
            if block == 0 and layer > 1:
                keys[f"{p}.downsample.0.weight"] = (planes, cin, 1, 1)
                bn(f"{p}.downsample.1", planes)
        inplanes = planes
    keys["fc.weight"], keys["fc.bias"] = (1000, 512), (1000,)
    return keys


def _fake_weights() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    out = {}
    for k, shape in torchvision_resnet18_layout().items():
        if k.endswith("num_batches_tracked"):
            out[k] = torch.randint(0, 100, shape, generator=g)
        elif k.endswith("running_var"):
            out[k] = torch.rand(shape, generator=g) + 0.5  # a variance is positive
        else:
            out[k] = torch.randn(shape, generator=g) * 0.05
    return out


def test_resnet_state_dict_matches_torchvision_layout() -> None:
    ours = {k: tuple(v.shape) for k, v in ResNet("resnet18").state_dict().items()}
    assert ours == torchvision_resnet18_layout()


@pytest.mark.parametrize("suffix", [".pth", ".safetensors"])
def test_pretrained_weights_load_into_the_trunk(tmp_path: Path, suffix: str, toy_shard: Path) -> None:
    weights = _fake_weights()
    path = tmp_path / f"resnet18{suffix}"
    if suffix == ".pth":
        torch.save(weights, path)
    else:
        save_file({k: v.contiguous() for k, v in weights.items()}, str(path))
    said: list[str] = []
    config = TrainConfig(
        toy_shard, tmp_path / "run", epochs=1, image_size=64, batch_size=8, pretrained=path, max_steps=1, lr=1e-12
    )
    train(config, say=said.append)
    assert said[0].startswith("loaded 120 trunk tensors")
    trunk = Policy.load(tmp_path / "run" / "model.pt").model.net.trunk.state_dict()
    # After one step at lr 1e-12 the convolution weights are still the pretrained ones.
    torch.testing.assert_close(trunk["layer4.1.conv2.weight"], weights["layer4.1.conv2.weight"], atol=1e-6, rtol=0)
    torch.testing.assert_close(trunk["conv1.weight"], weights["conv1.weight"], atol=1e-6, rtol=0)


def test_weights_of_another_architecture_are_refused() -> None:
    with pytest.raises(ValueError, match="other shapes"):
        load_torchvision_weights(ResNet("resnet18", base_width=32), _fake_weights())
    with pytest.raises(ValueError, match="missing"):
        load_torchvision_weights(ResNet("resnet34"), _fake_weights())


@pytest.mark.parametrize(("size", "cells"), [(224, 49), (96, 9), (64, 4)])
def test_twistnet_keeps_the_spatial_layout_through_the_reduction(size: int, cells: int) -> None:
    net = TwistNet(ModelConfig(image_size=size, base_width=8, reduce_channels=4, hidden=16))
    assert net.head[1].in_features == 4 * cells
    assert net(torch.zeros(2, 3, size, size)).shape == (2, 6)
    assert not hasattr(net.trunk, "fc") and not hasattr(net.trunk, "avgpool")


@pytest.mark.parametrize(("size", "cells"), [(224, 196), (96, 36), (64, 16)])
def test_output_stride_16_doubles_the_feature_maps_side_with_the_same_parameters(size: int, cells: int) -> None:
    net = TwistNet(ModelConfig(image_size=size, base_width=8, reduce_channels=4, hidden=16, output_stride=16))
    assert net.head[1].in_features == 4 * cells
    assert net(torch.zeros(2, 3, size, size)).shape == (2, 6)
    trunk16, trunk32 = ResNet(output_stride=16).state_dict(), ResNet().state_dict()
    assert {k: v.shape for k, v in trunk16.items()} == {k: v.shape for k, v in trunk32.items()}
    load_torchvision_weights(ResNet(output_stride=16), _fake_weights())  # ImageNet weights still load


def test_model_config_errors_name_the_field() -> None:
    with pytest.raises(TrainerError, match="output_stride must be 16 or 32"):
        ModelConfig(output_stride=8)
    with pytest.raises(TrainerError, match="image_size must be a multiple of 32"):
        ModelConfig(image_size=100)
    with pytest.raises(TrainerError, match="arch"):
        ModelConfig(arch="vgg")


@pytest.fixture(scope="module")
def run(toy_shard: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    train(
        TrainConfig(toy_shard, out, epochs=1, image_size=64, batch_size=16, base_width=8, hidden=32, reduce_channels=8),
        say=lambda line: None,
    )
    return out / "model.pt"


def test_policy_single_and_batch_calls_agree(run: Path) -> None:
    policy = Policy.load(run)
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(3)]
    batch = policy.batch(images)
    assert batch.shape == (3, 6)
    np.testing.assert_allclose(policy(images[1]), batch[1], atol=1e-5)
    assert policy.batch([]).shape == (0, 6)
    with pytest.raises(TrainerError, match="HxWx3 uint8"):
        policy(np.zeros((64, 64), np.uint8))


def test_policy_load_picks_the_fastest_installed_runtime_and_says_which(
    run: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib.util

    assert Policy.load(run).runtime == "onnxruntime"  # installed with demotape's dependencies
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None if name == "onnxruntime" else real(name))
    assert Policy.load(run).runtime == "torch"
    with pytest.raises(TrainerError, match="runtime must be one of auto, torch, onnxruntime"):
        Policy.load(run, runtime="tensorrt")


def test_runtimes_and_batchnorm_folding_agree(run: Path) -> None:
    from demotape.trainer.optimize import fuse_batchnorm

    torch_policy, ort_policy = Policy.load(run, runtime="torch"), Policy.load(run, runtime="onnxruntime")
    images = np.random.default_rng(1).integers(0, 255, (4, 64, 64, 3), dtype=np.uint8)
    np.testing.assert_allclose(torch_policy.batch(images), ort_policy.batch(images), atol=1e-4)
    x = torch_policy.preprocess(images)
    with torch.inference_mode():
        torch.testing.assert_close(fuse_batchnorm(torch_policy.model)(x), torch_policy.model(x), atol=1e-4, rtol=0)
    with pytest.raises(TrainerError, match="runtime"):
        Policy.load(run, runtime="tensorrt")


def test_onnx_and_torchscript_match_torch(run: Path, tmp_path: Path) -> None:
    import onnxruntime

    report = export_onnx(run, tmp_path / "p.onnx")
    assert report.max_abs_diff <= 1e-4
    policy = Policy.load(run)
    x = torch.randn(5, 3, 64, 64)
    session = onnxruntime.InferenceSession(str(report.path), providers=["CPUExecutionProvider"])
    got = session.run(["twist"], {"image": x.numpy()})[0]
    np.testing.assert_allclose(got, policy.model(x).detach().numpy(), atol=1e-4)
    meta = session.get_modelmeta().custom_metadata_map
    assert meta["demotape.image_size"] == "64"
    ts = export_torchscript(run, tmp_path / "p.ts")
    loaded = torch.jit.load(str(ts.path))
    torch.testing.assert_close(loaded(x), policy.model(x), atol=1e-4, rtol=0)
    with pytest.raises(TrainerError, match="--force"):
        export_onnx(run, tmp_path / "p.onnx")


def test_bad_checkpoints_are_clear(tmp_path: Path, run: Path) -> None:
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    with pytest.raises(TrainerError, match="not a readable checkpoint"):
        Policy.load(corrupt)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(1)}, foreign)
    with pytest.raises(TrainerError, match="not a demotape policy checkpoint"):
        Policy.load(foreign)
    data = torch.load(run, weights_only=True)
    data["model"]["arch"] = "resnet34"
    other = tmp_path / "other.pt"
    torch.save(data, other)
    with pytest.raises(TrainerError, match="do not match the recorded architecture"):
        Policy.load(other)
    with pytest.raises(TrainerError, match="no such checkpoint"):
        Policy.load(tmp_path / "missing.pt")


@pytest.fixture(scope="module")
def run_image_norm(toy_shard: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run-image-norm")
    config = TrainConfig(
        toy_shard, out, epochs=1, image_size=64, batch_size=16, base_width=8, hidden=32, reduce_channels=8
    )
    train(replace(config, input_norm="image"), say=lambda line: None)
    return out / "model.pt"


def test_image_input_norm_makes_a_channel_gain_and_offset_invisible() -> None:
    torch.manual_seed(0)
    x = torch.randn(2, 3, 64, 64)
    # a camera's exposure, white balance or the light's colour: each channel scaled and shifted alike
    y = x * torch.tensor([0.4, 0.6, 1.3]).view(1, 3, 1, 1) + torch.tensor([-0.8, 0.2, 0.5]).view(1, 3, 1, 1)
    outputs = {}
    for norm in ("image", "fixed"):
        torch.manual_seed(1)
        net = TwistNet(ModelConfig(image_size=64, base_width=8, reduce_channels=4, hidden=16, input_norm=norm)).eval()
        with torch.inference_mode():
            outputs[norm] = (net(x), net(y))
    a, b = outputs["image"]
    torch.testing.assert_close(b, a, atol=0.02 * float(a.abs().max()), rtol=0)
    a, b = outputs["fixed"]  # the ImageNet normalisation alone sees the change
    assert float((b - a).abs().max()) > 0.1 * float(a.abs().max())
    with pytest.raises(TrainerError, match="input_norm must be one of fixed, image"):
        ModelConfig(input_norm="per-pixel")


def test_an_image_norm_policy_agrees_across_runtimes_and_exports(run_image_norm: Path, tmp_path: Path) -> None:
    import onnxruntime

    images = np.random.default_rng(3).integers(0, 255, (4, 64, 64, 3), dtype=np.uint8)
    torch_policy = Policy.load(run_image_norm, runtime="torch")
    assert torch_policy.meta["model"]["input_norm"] == "image"
    np.testing.assert_allclose(
        torch_policy.batch(images), Policy.load(run_image_norm, runtime="onnxruntime").batch(images), atol=1e-4
    )
    report = export_onnx(run_image_norm, tmp_path / "p.onnx")
    assert report.max_abs_diff <= 1e-4
    x = torch.randn(3, 3, 64, 64)
    session = onnxruntime.InferenceSession(str(report.path), providers=["CPUExecutionProvider"])
    want = torch_policy.model(x).detach().numpy()
    np.testing.assert_allclose(session.run(["twist"], {"image": x.numpy()})[0], want, atol=1e-4)
