"""The Policy API: a trained TwistNet as a function from camera image to twist, in physical units (and, for a
net with a gripper output, the gripper command in [0, 1] after it); and the one call every policy family answers,
`policy.act(PolicyInput)` -> a chunk of actions (the regressor's a chunk of one; the chunk policy's,
`ChunkPolicy`, the next K)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from demotape.dataset import normalize_batch, normalize_image, resize_square

from . import checkpoint
from ._chunk_feeds import NamedFeeds, chunk_arrays, example_feeds, feed_names, onnx_bytes
from .chunk_model import ChunkNet, PhysicalChunkNet
from .config import AUTO, RUNTIMES, ChunkModelConfig, ModelConfig
from .errors import TrainerError
from .model import TwistNet
from .policy_input import PolicyInput


class PhysicalTwistNet(nn.Module):
    """TwistNet with the shard's de-normalisation built in: normalised image -> twist [m/s, rad/s] (B x 6); with
    a gripper output (`ModelConfig.gripper`) B x 7, the sigmoid of its logit last: the gripper command in [0, 1]
    (0 open .. 1 closed)."""

    def __init__(self, net: TwistNet, mean: Sequence[float], std: Sequence[float]) -> None:
        super().__init__()
        self.net = net
        self.gripper = net.config.gripper
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))

    def forward(self, x: torch.Tensor, down: torch.Tensor | None = None) -> torch.Tensor:
        out = self.net(x, down)
        if not self.gripper:
            return out * self.std + self.mean
        return torch.cat([out[:, :6] * self.std + self.mean, torch.sigmoid(out[:, 6:])], dim=1)


class MeanTwist(nn.Module):
    """An ensemble's policy net: the mean of its members' `PhysicalTwistNet` twists [m/s, rad/s] (and of their
    gripper commands, where they have a gripper output)."""

    def __init__(self, members: Sequence[PhysicalTwistNet]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, x: torch.Tensor, down: torch.Tensor | None = None) -> torch.Tensor:
        return torch.stack([member(x, down) for member in self.members]).mean(dim=0)


def _physical(where: str | Path, data: dict[str, Any]) -> tuple[PhysicalTwistNet, ModelConfig]:
    """One run's checkpoint dict as its net with the twist de-normalisation, and its architecture."""
    try:
        config = ModelConfig(**data["model"])
        net = TwistNet(config)
        net.load_state_dict(data["state_dict"])
    except (KeyError, TypeError, RuntimeError) as err:
        # load_state_dict lists every mismatch on its own line; one line of it names the problem.
        detail = " ".join(str(err).split())[:200]
        raise TrainerError(f"{where}: weights do not match the recorded architecture: {detail}") from None
    stats = [data.get(key) for key in ("twist_mean", "twist_std")]
    if not all(isinstance(v, list) and len(v) == 6 and all(isinstance(x, int | float) for x in v) for v in stats):
        raise TrainerError(f"{where}: twist_mean and twist_std must hold 6 numbers each: not a usable checkpoint")
    return PhysicalTwistNet(net, *stats), config  # type: ignore[arg-type]


class _Uint8Input(nn.Module):
    """Bx S x S x 3 uint8 RGB -> the wrapped model's output (the twist, and the gripper command where it has one):
    the ImageNet normalisation inside the graph, so ONNX Runtime takes the camera's bytes as they are (one fused
    pass instead of numpy's float copies)."""

    scale: torch.Tensor
    shift: torch.Tensor

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        from demotape.dataset import IMAGENET_MEAN, IMAGENET_STD

        self.net = net
        self.register_buffer("scale", torch.tensor(1.0 / (255.0 * IMAGENET_STD)).view(1, 3, 1, 1))
        self.register_buffer("shift", torch.tensor(-IMAGENET_MEAN / IMAGENET_STD).view(1, 3, 1, 1))

    def forward(self, rgb: torch.Tensor, down: torch.Tensor | None = None) -> torch.Tensor:
        return self.net(rgb.permute(0, 3, 1, 2).float() * self.scale + self.shift, down)


def best_runtime() -> str:
    """The fastest runtime installed here: ONNX Runtime (about half torch's CPU latency), else torch."""
    import importlib.util

    return "onnxruntime" if importlib.util.find_spec("onnxruntime") is not None else "torch"


class Policy:
    """A trained policy: `policy(image)` -> (vx, vy, vz, wx, wy, wz) in the end-effector frame, then, for a policy
    trained on a shard with a gripper (`has_gripper`), the gripper command in [0, 1] (0 open .. 1 closed).

    Load with `Policy.load(RUN_DIR/model.pt)`. Images are HxWx3 uint8 RGB of any size: the policy resizes
    and normalises them exactly as training did. `model` is the torch module (BatchNorm as trained);
    inference runs on BatchNorm-folded weights, in ONNX Runtime where it is installed (about half torch's
    latency on a CPU; see benchmarks/infer_speed.py), else in torch; `runtime` says which one runs.
    """

    def __init__(
        self,
        model: PhysicalTwistNet | MeanTwist,
        image_size: int,
        meta: dict[str, Any],
        device: torch.device,
        runtime: str = AUTO,
    ) -> None:
        from .optimize import fuse_batchnorm

        if runtime == AUTO:
            runtime = best_runtime() if device.type == "cpu" else "torch"
        if runtime not in RUNTIMES:
            raise TrainerError(f"runtime must be one of {AUTO}, {', '.join(RUNTIMES)}, got {runtime!r}")
        self.model = model.eval()
        self.image_size = image_size
        self.meta = meta
        self.device = device
        self.runtime = runtime
        self._fused = fuse_batchnorm(self.model)
        self._session = self._onnx_session() if runtime == "onnxruntime" else None

    def _onnx_session(self) -> Any:
        import io

        try:
            import onnxruntime
        except ImportError:
            raise TrainerError("runtime onnxruntime needs the onnxruntime package") from None
        buffer = io.BytesIO()
        rgb = torch.zeros(1, self.image_size, self.image_size, 3, dtype=torch.uint8)
        names = ["rgb", "down"] if self.needs_down else ["rgb"]
        torch.onnx.export(
            _Uint8Input(self._fused).cpu(),
            (rgb, torch.zeros(1, 3)) if self.needs_down else (rgb,),
            buffer,  # type: ignore[arg-type]  # a file object is accepted too
            input_names=names,
            output_names=[self.output_name],
            dynamic_axes={**{name: {0: "batch"} for name in names}, self.output_name: {0: "batch"}},
            opset_version=17,
            dynamo=False,
        )
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        options.inter_op_num_threads = 1  # one graph, run op by op: a second pool would only contend
        return onnxruntime.InferenceSession(buffer.getvalue(), options, providers=["CPUExecutionProvider"])

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu", runtime: str = AUTO) -> Policy:
        """Reads a checkpoint written by `demotape train`, or an ensemble of them (`demotape ensemble`: the
        policy's twist is its members' mean).

        Args:
            path: RUN_DIR/model.pt (or last.pt), or an ensemble checkpoint.
            device: torch device for the torch runtime.
            runtime: "auto" (ONNX Runtime on a CPU where it is installed, else torch; `policy.runtime` says
                which), "torch" or "onnxruntime" (CPU).

        Raises:
            TrainerError: not a readable demotape checkpoint, or weights that do not fit its architecture.
        """
        data = checkpoint.load(path, kinds=(checkpoint.KIND, checkpoint.ENSEMBLE_KIND))
        if data["kind"] == checkpoint.ENSEMBLE_KIND:
            return cls._load_ensemble(path, data, device, runtime)
        if data.get("policy") == "chunk":
            return ChunkPolicy.from_checkpoint(path, data, device, runtime)
        model, config = _physical(path, data)
        meta = {k: v for k, v in data.items() if k != "state_dict"}
        return cls(model.to(device), config.image_size, meta, torch.device(device), runtime)

    @classmethod
    def _load_ensemble(cls, path: str | Path, data: dict[str, Any], device: str, runtime: str) -> Policy:
        """An ensemble checkpoint (`demotape.trainer.ensemble`): its members' mean twist; the metadata is its
        first member's (shard, task, model, epoch), with `members` listing each."""
        from .ensemble import member_info

        members = data.get("members")
        if not isinstance(members, list) or len(members) < 2 or not all(isinstance(m, dict) for m in members):
            raise TrainerError(f"{path}: an ensemble checkpoint must hold 2 or more members")
        built = [_physical(f"{path} member {i}", m) for i, m in enumerate(members)]
        if len({(c.image_size, c.down_input, c.gripper) for _, c in built}) > 1:
            raise TrainerError(f"{path}: its members differ in image size, inputs or outputs")
        model = MeanTwist([net for net, _ in built]).to(device)
        meta = {k: v for k, v in members[0].items() if k != "state_dict"}
        meta["members"] = member_info(data)
        return cls(model, built[0][1].image_size, meta, torch.device(device), runtime)

    @property
    def family(self) -> str:
        """The policy family: "regressor" (the paper's, this class) or "chunk" (`ChunkPolicy`)."""
        return str(self.meta.get("policy", "regressor"))

    @property
    def chunk(self) -> int:
        """The actions `act` gives per tick: 1 (this tick's twist)."""
        return 1

    def act(self, inputs: PolicyInput) -> npt.NDArray[np.float64]:
        """This tick's action as a chunk of one: 1 x 6 float64 [m/s, rad/s] (1 x 7 with the gripper command), from
        the wrist image (and the pose's `down` where the policy takes it), the call every policy family answers.

        Raises:
            TrainerError: no wrist image.
        """
        from demotape.robot import Pose
        from demotape.robot.task.rig import WRIST_CAMERA

        if WRIST_CAMERA not in inputs.images:
            raise TrainerError(
                f"this policy reads the wrist camera; the input has: {', '.join(inputs.images) or 'none'}"
            )
        down = Pose(*inputs.pose).down if self.needs_down else None
        return self(inputs.images[WRIST_CAMERA], down)[None]

    @property
    def needs_down(self) -> bool:
        """Whether the policy also takes which way is down in the camera's frame (`ModelConfig.down_input`):
        `policy(image, down)`, with `down` from the arm's pose (`demotape.robot.Pose.down`)."""
        return bool(self.meta.get("model", {}).get("down_input", False))

    @property
    def has_gripper(self) -> bool:
        """Whether the policy also gives the gripper command (`ModelConfig.gripper`): its output is then 7
        floats, the twist and the command in [0, 1]."""
        return bool(self.meta.get("model", {}).get("gripper", False))

    @property
    def outputs(self) -> int:
        """How many floats the policy gives per image: 6 (the twist), 7 with the gripper command."""
        return 7 if self.has_gripper else 6

    @property
    def output_name(self) -> str:
        """The ONNX graph's output: `twist` (B x 6), or `action` (B x 7: the twist, then the gripper command)."""
        return "action" if self.has_gripper else "twist"

    def _downs(self, downs: Any, n: int) -> torch.Tensor | None:
        if not self.needs_down:
            return None
        if downs is None:
            raise TrainerError(
                "this policy takes which way is down in the camera's frame too (down_input): give the arm's "
                "pose's `down` beside each image"
            )
        array = np.asarray(downs, dtype=np.float32).reshape(-1, 3)
        if len(array) != n:
            raise TrainerError(f"{n} images but {len(array)} down vectors")
        return torch.from_numpy(array)

    def _resized(self, images: Sequence[npt.NDArray[np.uint8]] | npt.NDArray[np.uint8]) -> list[npt.NDArray[np.uint8]]:
        arrays = [np.asarray(im) for im in images]
        for im in arrays:
            if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
                raise TrainerError(f"policy input must be HxWx3 uint8 RGB, got {im.shape} {im.dtype}")
        return [resize_square(im, self.image_size) for im in arrays]

    def preprocess(self, images: Sequence[npt.NDArray[np.uint8]] | npt.NDArray[np.uint8]) -> torch.Tensor:
        """uint8 RGB images -> the model's input batch (resized, ImageNet-normalised, Bx3xSxS float32)."""
        batch = np.stack([normalize_image(im) for im in self._resized(images)])
        return torch.from_numpy(batch).to(self.device)

    def batch(
        self, images: Sequence[npt.NDArray[np.uint8]] | npt.NDArray[np.uint8], downs: Any = None
    ) -> npt.NDArray[np.float64]:
        """Twists for many images at once: N x 6 float64 [m/s, rad/s] (offline replay; N x 7 with the gripper
        command last where `has_gripper`); `downs` (N x 3) where the policy takes which way is down (`needs_down`)."""
        if len(images) == 0:
            return np.zeros((0, self.outputs))
        down = self._downs(downs, len(images))
        if self._session is not None:
            feed = {"rgb": np.stack(self._resized(images))}
            if down is not None:
                feed["down"] = down.numpy()
            return np.asarray(self._session.run([self.output_name], feed)[0], dtype=np.float64)
        x = self.preprocess(images)
        with torch.inference_mode():
            out = self._fused(x, None if down is None else down.to(self.device))
        return out.cpu().numpy().astype(np.float64)

    def __call__(self, image: npt.NDArray[np.uint8], down: Any = None) -> npt.NDArray[np.float64]:
        """The twist for one HxWx3 uint8 RGB image: a float64 array of 6 [m/s, rad/s] (7 where `has_gripper`:
        then the gripper command in [0, 1]); `down` (3 numbers, the arm's `Pose.down`) where the policy takes which
        way is down."""
        return self.batch([image], None if down is None else [down])[0]


class ChunkPolicy(Policy):
    """A trained chunk policy (`TrainConfig.policy = "chunk"`): `policy.act(PolicyInput)` -> K x 6 float64, the
    next K twists [m/s, rad/s] in the end-effector frame from this tick on (K x 7 with `has_gripper`: the gripper
    command in [0, 1] last). Load with `Policy.load`; `cameras`, `needs_state`, `wrench_history` say what its
    `PolicyInput` must hold. It reads several inputs, so `policy(image)` and `batch(images)` refuse; `act` is
    the one call every policy answers."""

    def __init__(
        self,
        model: PhysicalChunkNet,
        config: ChunkModelConfig,
        meta: dict[str, Any],
        device: torch.device,
        runtime: str = AUTO,
    ) -> None:
        self.config = config
        super().__init__(model, config.image_size, meta, device, runtime)  # type: ignore[arg-type]

    @property
    def chunk(self) -> int:
        """K, the actions `act` gives per tick."""
        return self.config.chunk

    @property
    def cameras(self) -> tuple[str, ...]:
        """The cameras it reads, by name, every one needed in `PolicyInput.images`."""
        return self.config.cameras

    @property
    def needs_state(self) -> bool:
        """Whether it reads the flange pose (and the gripper opening, where it was trained with one)."""
        return self.config.state_dim > 0

    @property
    def wrench_history(self) -> int:
        """H, the ticks of wrench it reads (0: none)."""
        return self.config.wrench_history

    @property
    def output_name(self) -> str:
        """Its ONNX graph's output: `action`, B x K x 6 (B x K x 7 with the gripper command)."""
        return "action"

    def _onnx_session(self) -> Any:
        try:
            import onnxruntime
        except ImportError:
            raise TrainerError("runtime onnxruntime needs the onnxruntime package") from None
        names = feed_names(self.config, "rgb_")
        graph = onnx_bytes(
            NamedFeeds(self._fused, self.config, uint8=True), self.config, example_feeds(self.config, 1, True), names
        )
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        options.inter_op_num_threads = 1  # one graph, run op by op: a second pool would only contend
        return onnxruntime.InferenceSession(graph, options, providers=["CPUExecutionProvider"])

    def act(self, inputs: PolicyInput) -> npt.NDArray[np.float64]:
        """The next K actions from this tick's inputs: K x 6 twists [m/s, rad/s], end-effector frame (K x 7 with the
        gripper command in [0, 1] last).

        Raises:
            TrainerError: the input lacks what the policy reads (`_chunk_feeds.chunk_arrays`).
        """
        a = chunk_arrays(self.config, inputs, lambda image: self._resized([image])[0])
        feeds: list[npt.NDArray[Any]] = [a.images[:, c] for c in range(len(self.cameras))]
        feeds += [a.states] * self.needs_state + [a.wrenches] * bool(self.wrench_history)
        if self._session is not None:
            names = feed_names(self.config, "rgb_")
            return np.asarray(self._session.run(["action"], dict(zip(names, feeds, strict=True)))[0][0], np.float64)
        images = normalize_batch(torch.from_numpy(a.images).permute(0, 1, 4, 2, 3).to(self.device))
        with torch.inference_mode():
            out = self._fused(
                images, torch.from_numpy(a.states).to(self.device), torch.from_numpy(a.wrenches).to(self.device)
            )
        return out[0].cpu().numpy().astype(np.float64)

    def batch(self, images: Any, downs: Any = None) -> npt.NDArray[np.float64]:
        """Refused: a chunk policy reads a `PolicyInput` per tick (`act`)."""
        raise TrainerError("a chunk policy reads every camera, the state and the wrench: call policy.act(PolicyInput)")

    def __call__(self, image: Any, down: Any = None) -> npt.NDArray[np.float64]:
        """Refused: a chunk policy reads a `PolicyInput` per tick (`act`)."""
        raise TrainerError("a chunk policy reads every camera, the state and the wrench: call policy.act(PolicyInput)")

    @classmethod
    def from_checkpoint(cls, path: str | Path, data: Mapping[str, Any], device: str, runtime: str) -> ChunkPolicy:
        """A chunk run's checkpoint dict (`Policy.load` reads the file and hands it over).

        Raises:
            TrainerError: weights that do not fit the recorded architecture, or twist statistics that are not 6
                numbers each.
        """
        try:
            model = dict(data["model"])
            config = ChunkModelConfig(**{**model, "cameras": tuple(model["cameras"])})
            net = ChunkNet(config)
            net.load_state_dict(data["state_dict"])
        except (KeyError, TypeError, RuntimeError) as err:
            detail = " ".join(str(err).split())[:200]
            raise TrainerError(f"{path}: weights do not match the recorded chunk architecture: {detail}") from None
        stats = [data.get(key) for key in ("twist_mean", "twist_std")]
        if not all(isinstance(v, list) and len(v) == 6 for v in stats):
            raise TrainerError(f"{path}: twist_mean and twist_std must hold 6 numbers each: not a usable checkpoint")
        physical = PhysicalChunkNet(net, *stats).to(device)  # type: ignore[arg-type]
        meta = {k: v for k, v in data.items() if k != "state_dict"}
        if runtime == AUTO:
            runtime = best_runtime() if torch.device(device).type == "cpu" else "torch"
        return cls(physical, config, meta, torch.device(device), runtime)
