"""Bad inputs across the command line: one line on stderr naming the problem, exit 2, no partial output and
inputs left as they were; problems the slicer tolerates are one-line warnings with the drop counted instead.

Static inputs live in tests/data/bad/ (written by tools/make_bad_corpus.py); inputs that need real components
(a sim session, a shard, a trained checkpoint, and tampered copies of them) are built once per module here.
In an argv, `<name>` is a copy of corpus file `name` in the test's own directory and `<out>` a path that
does not exist yet.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from demotape.cli import main
from demotape.recorder import RecordResult
from tests._lerobot import BROKEN, broken

BAD = Path(__file__).resolve().parent / "data" / "bad"
TOO_BIG = str(1 << 63)


def _shards(built: Path) -> None:
    """Tampered copies of a real shard."""
    shard = built / "shard"

    def tamper(name: str, edit: Callable[[dict], object] | None = None, raw: str | None = None) -> Path:
        copy = built / name
        shutil.copytree(shard, copy)
        manifest = copy / "manifest.json"
        if raw is not None:
            manifest.write_text(raw)
        elif edit is not None:
            data = json.loads(manifest.read_text())
            edit(data)
            manifest.write_text(json.dumps(data))
        return copy

    tamper("shard_frames", lambda m: m.update(frames=m["frames"] + 1000))
    tamper("shard_not_json", raw="{ not json")
    tamper("shard_a_list", raw="[1, 2, 3]")
    tamper("shard_files_entry", lambda m: m["files"][0].pop("bytes"))
    tamper("shard_traversal", lambda m: m["files"][0].update(name="../../manifest.json"))
    tamper("shard_twist_std", lambda m: m["twist"].update(std=[1.0, 2.0]))
    tamper("shard_future", lambda m: m.update(format_version=99))
    part = tamper("shard_part_modified") / "part-00000.parquet"
    data = bytearray(part.read_bytes())
    data[len(data) // 2] ^= 0xFF
    part.write_bytes(bytes(data))
    (tamper("shard_part_missing") / "part-00000.parquet").unlink()


def _checkpoints(built: Path) -> None:
    """A real checkpoint and copies of it that are corrupt or describe another architecture."""
    import torch

    model = built / "model.pt"
    state = torch.load(model, weights_only=True)
    torch.save({**state, "model": {**state["model"], "hidden": 2 * state["model"]["hidden"]}}, built / "other_arch.pt")
    torch.save({**state, "model": {**state["model"], "arch": "resnet34"}}, built / "resnet34_label.pt")
    torch.save({**state, "twist_mean": [0.0, 0.0, 0.0]}, built / "bad_stats.pt")
    torch.save(state["state_dict"], built / "weights_only.pt")  # a bare state dict, not a demotape checkpoint
    (built / "truncated.pt").write_bytes(model.read_bytes()[:4096])
    trunk = {k.removeprefix("trunk."): v for k, v in state["state_dict"].items() if k.startswith("trunk.")}
    torch.save(trunk, built / "narrow_trunk.pth")  # a resnet18 trunk of width 8: not the width-64 one train builds


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory, record: Callable[..., RecordResult]) -> Path:
    """The corpus inputs built from real components: sim session, toy session, shard, checkpoint, variants."""
    from demotape.dataset import SliceConfig, slice_sessions
    from demotape.trainer import TrainConfig, train
    from tests.trainer.conftest import write_toy_session

    built = tmp_path_factory.mktemp("built")
    session = record(minutes=0.3).path  # 18 s of sim (seed 0): its one demo fills the last few seconds
    shutil.copy(session, built / "session.mcap")
    data = session.read_bytes()
    (built / "session_truncated.mcap").write_bytes(data[: int(len(data) * 0.9)])  # cut inside the demo
    toy = write_toy_session(built / "toy.mcap", frames=120)
    (summary,) = slice_sessions(SliceConfig((toy,), built / "shards", (1.0,), val_fraction=0.25), warn=lambda _: None)
    summary.path.rename(built / "shard")
    _shards(built)
    for kind in BROKEN:
        broken(kind, built / f"lerobot_{kind}")
    tiny = {"image_size": 64, "batch_size": 16, "base_width": 8, "hidden": 32, "reduce_channels": 8, "max_steps": 3}
    train(TrainConfig(built / "shard", built / "run", epochs=1, **tiny), say=lambda _: None)
    shutil.copy(built / "run" / "model.pt", built / "model.pt")
    _checkpoints(built)
    return built


def _digests(root: Path) -> dict[str, str]:
    """Every path under `root` with its sha256 (directories as "dir")."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(root.rglob("*"))
    }


def _argv(template: list[str], built: Path, tmp: Path) -> list[str]:
    """Resolves `<name>` (a private copy of a corpus file or directory) and `<out>` (a fresh path)."""
    inputs = tmp / "in"
    inputs.mkdir(exist_ok=True)
    out = []
    for arg in template:
        if arg.startswith("<"):
            name, rest = arg[1:].split(">", 1)
            if name == "out":
                path = tmp / "out"
            else:
                src = BAD / name if (BAD / name).exists() else built / name
                path = inputs / name
                if not path.exists():
                    (shutil.copytree if src.is_dir() else shutil.copy)(src, path)
            arg = str(path) + rest
        out.append(arg)
    return out


def _can_write_in(directory: Path) -> bool:
    """Whether a file can be created in `directory` despite its mode (root, or CAP_DAC_OVERRIDE, can)."""
    try:
        (directory / ".probe").touch()
    except PermissionError:
        return False
    (directory / ".probe").unlink()
    return True


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    code = main(argv)
    return code, capsys.readouterr().err.strip().splitlines()


ERRORS = [
    # info: not MCAP, or broken before the header; missing or not a file
    pytest.param(["info", "<empty.mcap>"], "empty file", id="info-empty"),
    pytest.param(["info", "<garbage.mcap>"], "bad magic", id="info-garbage"),
    pytest.param(["info", "<wrong_magic.mcap>"], "bad magic", id="info-wrong-magic"),
    pytest.param(["info", "<magic_only.mcap>"], "without a footer", id="info-magic-only"),
    pytest.param(["info", "<truncated_header.mcap>"], "truncated record (opcode 0x01)", id="info-truncated-header"),
    pytest.param(["info", "<huge_record_length.mcap>"], f"needs {TOO_BIG} bytes", id="info-record-length-2^63"),
    pytest.param(["info", "<bad_bag>"], "is a directory", id="info-directory"),
    pytest.param(["info", "<out>/none.mcap"], "no such file", id="info-missing-file"),
    # recover
    pytest.param(["recover", "<empty.mcap>"], "empty file", id="recover-empty"),
    pytest.param(["recover", "<garbage.mcap>"], "bad magic", id="recover-garbage"),
    pytest.param(["recover", "<truncated_header.mcap>"], "truncated record", id="recover-truncated-header"),
    pytest.param(["recover", "<huge_record_length.mcap>"], f"needs {TOO_BIG} bytes", id="recover-record-length-2^63"),
    pytest.param(["recover", "<session.mcap>", "-o", "<wrong_topics.mcap>"], "--force", id="recover-output-exists"),
    pytest.param(
        ["recover", "<session.mcap>", "-o", "<empty.mcap>/x.mcap"], "Not a directory", id="recover-out-in-a-file"
    ),
    # slice: unreadable inputs, topics or schemas that are not what was asked, nowhere to write
    pytest.param(["slice", "<empty.mcap>", "--out", "<out>"], "empty file", id="slice-empty"),
    pytest.param(["slice", "<garbage.mcap>", "--out", "<out>"], "bad magic", id="slice-garbage"),
    pytest.param(["slice", "<huge_record_length.mcap>", "--out", "<out>"], "no image topic", id="slice-record-2^63"),
    pytest.param(["slice", "<wrong_topics.mcap>", "--out", "<out>"], "no image topic", id="slice-wrong-topics"),
    pytest.param(["slice", "<wrong_schema.mcap>", "--out", "<out>"], "no image topic", id="slice-wrong-schema"),
    pytest.param(
        ["slice", "<nan_inf_twists.mcap>", "--out", "<out>", "--image-topic", "/camera/image/compressed"],
        "no image topic '/camera/image/compressed'; usable topics: /cam/image",
        id="slice-image-topic-absent",
    ),
    pytest.param(
        ["slice", "<nan_inf_twists.mcap>", "--out", "<out>", "--twist-topic", "/cam/image"],
        "'/cam/image' is sensor_msgs/msg/CompressedImage, not one of",
        id="slice-twist-topic-is-an-image",
    ),
    pytest.param(["slice", "<out>/none.mcap", "--out", "<out>"], "no such input", id="slice-missing-input"),
    pytest.param(["slice", "<bad_bag>", "--out", "<out>"], "cannot read ROS 2 bag", id="slice-bad-bag"),
    pytest.param(["slice", "<toy.mcap>", "--out", "<empty.mcap>/shards"], "cannot create", id="slice-out-in-a-file"),
    # slice: LeRobot datasets that are not v3.0, lack a feature, hold no twist, or are cut short
    pytest.param(["slice", "<lerobot_no_info>", "--out", "<out>"], "no meta/info.json", id="slice-lerobot-no-info"),
    pytest.param(["slice", "<lerobot_v21>", "--out", "<out>"], "is a LeRobot v2.1 dataset", id="slice-lerobot-v21"),
    pytest.param(
        ["slice", "<lerobot_no_action>", "--out", "<out>"], "no feature 'action'", id="slice-lerobot-no-action"
    ),
    pytest.param(
        ["slice", "<lerobot_joint_action>", "--out", "<out>"], "not a twist named", id="slice-lerobot-joint-action"
    ),
    pytest.param(
        ["slice", "<lerobot_seven_d_action>", "--out", "<out>", "--lerobot-action", "action:0,1,2"],
        "must pick 6",
        id="slice-lerobot-mapping-of-three",
    ),
    pytest.param(
        ["slice", "<lerobot_truncated_parquet>", "--out", "<out>"], "cannot read", id="slice-lerobot-truncated-parquet"
    ),
    pytest.param(["slice", "<lerobot_truncated_mp4>", "--out", "<out>"], "truncated", id="slice-lerobot-truncated-mp4"),
    pytest.param(["info", "<lerobot_v21>"], "is a LeRobot v2.1 dataset", id="info-lerobot-v21"),
    # dataset export: a tampered shard, an output that exists, a rate the frames cannot fill
    pytest.param(
        ["dataset", "export", "<shard_part_modified>", "--to", "lerobot", "--out", "<out>"],
        "does not match",
        id="dataset-export-tampered-shard",
    ),
    pytest.param(
        ["dataset", "export", "<shard>", "--to", "lerobot", "--out", "<shard_frames>"],
        "exists; pass --force",
        id="dataset-export-output-exists",
    ),
    pytest.param(
        ["dataset", "export", "<shard>", "--to", "lerobot", "--out", "<out>", "--fps", "60"],
        "grid slots without a recorded frame",
        id="dataset-export-fps-too-high",
    ),
    # dataset info: missing, not a shard, tampered manifest or files
    pytest.param(["dataset", "info", "<out>"], "no such shard directory", id="dataset-info-missing-dir"),
    pytest.param(["dataset", "info", "<bad_bag>"], "not a shard", id="dataset-info-not-a-shard"),
    pytest.param(["dataset", "info", "<shard_frames>"], "the manifest says", id="dataset-info-frames-tampered"),
    pytest.param(["dataset", "info", "<shard_not_json>"], "not valid JSON", id="dataset-info-manifest-not-json"),
    pytest.param(["dataset", "info", "<shard_a_list>"], "not a shard manifest", id="dataset-info-manifest-a-list"),
    pytest.param(["dataset", "info", "<shard_files_entry>"], "files[0] needs", id="dataset-info-file-entry"),
    pytest.param(["dataset", "info", "<shard_traversal>"], "plain name", id="dataset-info-path-traversal"),
    pytest.param(["dataset", "info", "<shard_twist_std>"], "twist std must be 6", id="dataset-info-twist-stats"),
    pytest.param(["dataset", "info", "<shard_future>"], "readable version", id="dataset-info-future-version"),
    pytest.param(["dataset", "info", "<shard_part_modified>"], "does not match", id="dataset-info-part-modified"),
    pytest.param(["dataset", "info", "<shard_part_missing>"], "is missing", id="dataset-info-part-missing"),
    # train: no run directory appears when the shard or the weights are bad
    pytest.param(["train", "<out>/shard", "--out", "<out>/run"], "no such shard directory", id="train-missing-shard"),
    pytest.param(
        ["train", "<shard_part_modified>", "--out", "<out>", "--image-size", "64"],
        "does not match",
        id="train-tampered-shard",
    ),
    pytest.param(["train", "<shard_twist_std>", "--out", "<out>"], "twist std", id="train-tampered-twist-stats"),
    pytest.param(
        ["train", "<shard>", "--out", "<out>", "--image-size", "64", "--pretrained", "<not_a_checkpoint.pt>"],
        "cannot read weights",
        id="train-corrupt-pretrained",
    ),
    pytest.param(
        ["train", "<shard>", "--out", "<out>", "--image-size", "64", "--pretrained", "<narrow_trunk.pth>"],
        "other shapes",
        id="train-pretrained-of-another-width",
    ),
    pytest.param(
        ["train", "<shard>", "--out", "<empty.mcap>/run", "--image-size", "64", "--reduce-channels", "8"],
        "cannot create",
        id="train-out-in-a-file",
    ),
    # export: corrupt checkpoints, other architectures, nowhere to write
    pytest.param(
        ["export", "<not_a_checkpoint.pt>", "--onnx", "<out>"], "not a readable checkpoint", id="export-corrupt"
    ),
    pytest.param(["export", "<truncated.pt>", "--onnx", "<out>"], "not a readable checkpoint", id="export-truncated"),
    pytest.param(["export", "<other_arch.pt>", "--onnx", "<out>"], "do not match", id="export-other-architecture"),
    pytest.param(
        ["export", "<resnet34_label.pt>", "--torchscript", "<out>"], "do not match", id="export-resnet34-label"
    ),
    pytest.param(["export", "<weights_only.pt>", "--onnx", "<out>"], "not a demotape policy", id="export-bare-weights"),
    pytest.param(["export", "<bad_stats.pt>", "--onnx", "<out>"], "twist_mean and twist_std", id="export-bad-stats"),
    pytest.param(["export", "<bad_bag>/model.pt", "--onnx", "<out>"], "no such checkpoint", id="export-missing"),
    pytest.param(
        ["export", "<model.pt>", "--onnx", "<empty.mcap>/p.onnx"], "is not a directory", id="export-onnx-in-a-file"
    ),
    pytest.param(
        ["export", "<model.pt>", "--torchscript", "<empty.mcap>/p.pt"], "is not a directory", id="export-ts-in-a-file"
    ),
    # view
    pytest.param(["view", "<garbage.mcap>", "--save", "<out>"], "bad magic", id="view-garbage"),
    pytest.param(
        ["view", "<wrong_schema.mcap>", "--save", "<out>"], "carries std_msgs/msg/String", id="view-wrong-schema"
    ),
    pytest.param(["view", "<wrong_topics.mcap>", "--save", "<out>"], "has no images", id="view-wrong-topics"),
    pytest.param(
        ["view", "<not_jpeg.mcap>", "--policy", "<model.pt>", "--save", "<out>"],
        "not a decodable JPEG",
        id="view-not-jpeg-with-policy",
    ),
    pytest.param(
        ["view", "<toy.mcap>", "--policy", "<not_a_checkpoint.pt>", "--save", "<out>"],
        "not a readable checkpoint",
        id="view-corrupt-policy",
    ),
    pytest.param(["view", "<session.mcap>", "--save", "<empty.mcap>/v.rrd"], "is not a directory", id="view-in-a-file"),
    # replay
    pytest.param(
        ["replay", "<garbage.mcap>", "--policy", "<model.pt>", "--out", "<out>"], "bad magic", id="replay-garbage"
    ),
    pytest.param(
        ["replay", "<wrong_schema.mcap>", "--policy", "<model.pt>", "--out", "<out>"],
        "carries std_msgs/msg/String",
        id="replay-wrong-schema",
    ),
    pytest.param(
        ["replay", "<not_jpeg.mcap>", "--policy", "<model.pt>", "--out", "<out>"],
        "not a decodable JPEG",
        id="replay-not-jpeg",
    ),
    pytest.param(
        ["replay", "<toy.mcap>", "--policy", "<truncated.pt>", "--out", "<out>"],
        "not a readable checkpoint",
        id="replay-truncated-policy",
    ),
    pytest.param(
        ["replay", "<toy.mcap>", "--policy", "<other_arch.pt>", "--out", "<out>"],
        "do not match",
        id="replay-other-architecture",
    ),
    pytest.param(
        ["replay", "<shard_part_modified>", "--policy", "<model.pt>", "--out", "<out>"],
        "does not match",
        id="replay-tampered-shard",
    ),
    pytest.param(
        ["replay", "<toy.mcap>", "--policy", "<model.pt>", "--out", "<empty.mcap>/replay"],
        "cannot create",
        id="replay-out-in-a-file",
    ),
    # deploy: everything is checked before the first trial
    pytest.param(
        ["deploy", "<not_a_checkpoint.pt>", "--out", "<out>"], "not a readable checkpoint", id="deploy-corrupt-policy"
    ),
    pytest.param(["deploy", "<other_arch.pt>", "--out", "<out>"], "do not match", id="deploy-other-architecture"),
    pytest.param(
        ["deploy", "<model.pt>", "--out", "<out>", "--poses", "<bad_poses.toml>"],
        "offset has 3 numbers",
        id="deploy-bad-poses",
    ),
    pytest.param(
        ["deploy", "<model.pt>", "--out", "<out>", "--poses", "<garbage.mcap>"],
        "not a valid pose file",
        id="deploy-garbage-poses",
    ),
    pytest.param(
        ["deploy", "<model.pt>", "--out", "<out>", "--poses", "<out>/poses.toml"],
        "no such pose file",
        id="deploy-missing-poses",
    ),
    pytest.param(
        ["deploy", "<model.pt>", "--out", "<empty.mcap>/trials", "--runtime", "torch"],
        "cannot create",
        id="deploy-out-in-a-file",
    ),
]


@pytest.mark.parametrize(("argv", "needle"), ERRORS)
def test_bad_input_is_a_one_line_error_with_nothing_written(
    argv: list[str], needle: str, built: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _argv(argv, built, tmp_path)
    before = _digests(tmp_path)
    code, err = _run(args, capsys)
    assert code == 2, err
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert err[0].startswith(f"demotape {argv[0]}: error: ") and needle in err[0], err
    # Inputs unchanged, no output, no temporaries beside it.
    assert _digests(tmp_path) == before


WARNINGS = [
    pytest.param(["<nan_inf_twists.mcap>"], "NaN or infinite", {"nonfinite_twist": 3}, 17, id="nan-inf-twists"),
    pytest.param(["<non_monotonic.mcap>"], "go backwards", {"duplicate_stamp": 1}, 19, id="non-monotonic-stamps"),
    pytest.param(["<not_jpeg.mcap>"], "not whole JPEG", {"bad_image": 3}, 17, id="image-bytes-not-jpeg"),
    pytest.param(["<raw_bad_size.mcap>"], "not whole JPEG", {"bad_image": 3}, 17, id="raw-images-of-wrong-size"),
    pytest.param(
        ["<corrupt_cdr.mcap>"], "not valid geometry_msgs/msg/TwistStamped", {"bad_image": 1}, 19, id="corrupt-cdr"
    ),
    pytest.param(["<session_truncated.mcap>"], "truncated", {}, None, id="truncated-sim-session"),
]


@pytest.mark.parametrize(("inputs", "needle", "dropped", "frames"), WARNINGS)
def test_tolerated_input_problem_is_a_one_line_warning_and_a_counted_drop(
    inputs: list[str],
    needle: str,
    dropped: dict[str, int],
    frames: int | None,
    built: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = _argv(["slice", *inputs, "--out", "<out>", "--minutes", "1", "--quiet"], built, tmp_path)
    before = _digests(tmp_path / "in")
    code, err = _run(args, capsys)
    assert code == 0, err
    assert err and all(line.startswith("warning: ") for line in err), err
    assert any(needle in line for line in err), err
    manifest = json.loads((tmp_path / "out" / "cup-1" / "manifest.json").read_text())
    assert manifest["dropped"] == dropped
    assert frames is None or manifest["frames"] == frames
    assert manifest["frames"] > 0
    assert _digests(tmp_path / "in") == before
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["cup-1"]  # no temporaries left


def test_debug_adds_the_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run(["--debug", "info", str(BAD / "garbage.mcap")], capsys)
    assert code == 2 and err[0].startswith("Traceback") and err[-1].startswith("demotape info: error: ")


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(["slice", "<toy.mcap>", "--out", "<out>/shards"], id="slice"),
        pytest.param(["recover", "<session.mcap>", "-o", "<out>/x.mcap"], id="recover"),
        pytest.param(["export", "<model.pt>", "--onnx", "<out>/p.onnx"], id="export"),
        pytest.param(["view", "<session.mcap>", "--save", "<out>/v.rrd"], id="view"),
        pytest.param(["replay", "<toy.mcap>", "--policy", "<model.pt>", "--out", "<out>/replay"], id="replay"),
    ],
)
def test_unwritable_output_directory_is_a_one_line_error(
    argv: list[str], built: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _argv(argv, built, tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out").chmod(0o500)
    try:
        if _can_write_in(tmp_path / "out"):
            pytest.skip("read-only directories do not stop this user (root); the *-in-a-file cases stand in")
        before = _digests(tmp_path)
        code, err = _run(args, capsys)
        assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
        assert _digests(tmp_path) == before
    finally:
        (tmp_path / "out").chmod(0o700)
