"""The `demotape` command as a user runs it: help, version, record -> info, errors as one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from demotape import __version__
from demotape.cli import main
from demotape.recorder import RecordResult


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "demotape", *args], capture_output=True, text=True, timeout=120)


def test_version_and_help() -> None:
    proc = _run("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"demotape {__version__}"
    proc = _run("--help")
    assert proc.returncode == 0
    for command in ("record", "info", "recover"):
        assert command in proc.stdout
    assert "examples:" in proc.stdout


@pytest.mark.parametrize("command", ["record", "info", "recover"])
def test_each_command_has_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert "usage: demotape " + command in capsys.readouterr().out


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage:" in capsys.readouterr().out


def test_record_prints_the_path_last_and_info_json_reads_it(tmp_path: Path) -> None:
    proc = _run("record", "--out", str(tmp_path), "--minutes", "0.1", "--camera-size", "64", "--seed", "3")
    assert proc.returncode == 0, proc.stderr
    path = Path(proc.stdout.strip().splitlines()[-1])
    assert path.parent == tmp_path and path.suffix == ".mcap" and path.exists()
    info = _run("info", str(path), "--json")
    assert info.returncode == 0, info.stderr
    data = json.loads(info.stdout)
    assert data["topics"]["/camera/image/compressed"]["count"] == 180
    assert {"duration_s", "recorded_s", "demos", "topics", "metadata"} <= data.keys()
    table = _run("info", str(path))
    assert table.returncode == 0 and "/camera/image/compressed" in table.stdout


def test_info_and_recover_tables(session: RecordResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(session.path)]) == 0
    assert "demotape.session" in capsys.readouterr().out
    out = tmp_path / "r.mcap"
    assert main(["recover", str(session.path), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out) and "kept" in captured.err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["info", "/no/such/file.mcap"], "no such file"),
        (["recover", "/no/such/file.mcap"], "no such file"),
        (["record", "--out", "/proc/forbidden", "--minutes", "0.01"], "cannot create output directory"),
        (["record", "--out", "x", "--minutes", "0.01", "--camera-size", "3"], "camera_size"),
        (
            ["record", "--out", "x", "--minutes", "0.01", "--workspace", "/no/ws.toml"],
            "workspace file not found",
        ),
    ],
)
def test_errors_are_one_line_with_exit_code_2(args: list[str], needle: str, tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "demotape", *args], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    proc = _run("--debug", "info", str(tmp_path / "missing.mcap"))
    assert proc.returncode == 2 and "Traceback" in proc.stderr


def test_bad_minutes_is_a_usage_error() -> None:
    proc = _run("record", "--out", "x", "--minutes", "-1")
    assert proc.returncode == 2 and "must be > 0" in proc.stderr


def test_slice_prints_table_one_and_dataset_info_reads_a_shard(session: RecordResult, tmp_path: Path) -> None:
    proc = _run("slice", str(session.path), "--out", str(tmp_path), "--minutes", "0.3,0.6", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "training set" in proc.stdout and "cup-0.3" in proc.stdout and "cup-0.6" in proc.stdout
    info = _run("dataset", "info", str(tmp_path / "cup-0.6"), "--json")
    assert info.returncode == 0, info.stderr
    data = json.loads(info.stdout)
    assert data["name"] == "cup-0.6" and data["frames"] > 0 and data["demo_minutes"] == 0.6
    again = _run("slice", str(session.path), "--out", str(tmp_path), "--minutes", "0.3", "--quiet")
    assert again.returncode == 2 and "--force" in again.stderr and len(again.stderr.strip().splitlines()) == 1


def test_dataset_info_of_a_non_shard_is_one_line(tmp_path: Path) -> None:
    proc = _run("dataset", "info", str(tmp_path))
    assert proc.returncode == 2 and "not a shard" in proc.stderr and "Traceback" not in proc.stderr


def test_train_then_export_from_the_command_line(tmp_path: Path) -> None:
    from tests.trainer.conftest import write_toy_session

    session = write_toy_session(tmp_path / "toy.mcap", frames=120)
    assert _run("slice", str(session), "--out", str(tmp_path / "shards"), "--minutes", "1", "--quiet").returncode == 0
    shard = tmp_path / "shards" / "cup-1"
    proc = _run(
        "train",
        str(shard),
        "--out",
        str(tmp_path / "run"),
        "--epochs",
        "1",
        "--image-size",
        "64",
        "--batch-size",
        "16",
        "--quiet",
    )
    assert proc.returncode == 0, proc.stderr
    model = Path(proc.stdout.strip().splitlines()[-1])
    assert model == tmp_path / "run" / "model.pt" and model.exists()
    assert "training from scratch" in proc.stderr
    again = _run("train", str(shard), "--out", str(tmp_path / "run"), "--epochs", "1", "--quiet")
    assert again.returncode == 2 and "--resume" in again.stderr and "Traceback" not in again.stderr
    exported = _run("export", str(model), "--onnx", str(tmp_path / "p.onnx"))
    assert exported.returncode == 0, exported.stderr
    assert (tmp_path / "p.onnx").exists() and "max |export - torch|" in exported.stderr
    bad = _run("export", str(tmp_path / "missing.pt"), "--onnx", str(tmp_path / "q.onnx"))
    assert bad.returncode == 2 and "no such checkpoint" in bad.stderr


def test_view_and_replay_from_the_command_line(session: RecordResult, tmp_path: Path) -> None:
    from tests.trainer.conftest import write_toy_session

    toy = write_toy_session(tmp_path / "toy.mcap", frames=120)
    assert _run("slice", str(toy), "--out", str(tmp_path / "sh"), "--minutes", "1", "--quiet").returncode == 0
    trained = _run(
        "train",
        str(tmp_path / "sh" / "cup-1"),
        "--out",
        str(tmp_path / "run"),
        "--epochs",
        "1",
        "--image-size",
        "64",
        "--quiet",
    )
    assert trained.returncode == 0, trained.stderr
    viewed = _run("view", str(session.path), "--save", str(tmp_path / "s.rrd"))
    assert viewed.returncode == 0, viewed.stderr
    assert viewed.stdout.strip() == str(tmp_path / "s.rrd")
    replayed = _run(
        "replay",
        str(session.path),
        "--policy",
        str(tmp_path / "run" / "model.pt"),
        "--out",
        str(tmp_path / "rep"),
        "--top",
        "3",
    )
    assert replayed.returncode == 0, replayed.stderr
    assert "MAE" in replayed.stdout and replayed.stdout.strip().endswith("policy.mcap")
    missing = _run("replay", str(session.path), "--policy", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "r2"))
    assert missing.returncode == 2 and "no such checkpoint" in missing.stderr and not (tmp_path / "r2").exists()


def test_train_preset_sets_the_recipe_and_explicit_flags_win() -> None:
    from demotape.cli import build_parser
    from demotape.cli.trainer import train_settings as _train_settings

    def settings(*flags: str) -> dict[str, object]:
        return _train_settings(build_parser().parse_args(["train", "SHARD", "--out", "RUN", *flags]))

    assert settings() == {}  # TrainConfig's own defaults
    fast = settings("--preset", "fast")
    assert fast["image_size"] == 96 and fast["output_stride"] == 16 and fast["rotate90"] is True
    assert fast["precision"] == "auto" and fast["cache_images"] is True and fast["base_width"] == 32
    mixed = settings("--preset", "fast", "--image-size", "64", "--no-rotate90", "--epochs", "3")
    assert (mixed["image_size"], mixed["rotate90"], mixed["epochs"], mixed["output_stride"]) == (64, False, 3, 16)
    assert settings("--precision", "bf16") == {"precision": "bf16"}


def test_train_preset_takes_the_shards_task_recipe(shard: Path, tmp_path: Path) -> None:
    """A task's `[recipe]` travels in the shard's manifest: `train --preset` teaches it so, as `experiment`
    does (a cup-varied shard trained with the bare fast preset would lose its input normalisation); a flag
    given still wins, and without a preset nothing of it applies."""
    import shutil

    from demotape.cli import build_parser
    from demotape.cli.trainer import train_settings as _train_settings

    taught = tmp_path / "shard"
    shutil.copytree(shard, taught)
    manifest = json.loads((taught / "manifest.json").read_text())
    manifest["task"]["spec"]["recipe"] = {"input_norm": "image", "epochs": 7, "fps": 10.0, "members": 2}
    (taught / "manifest.json").write_text(json.dumps(manifest))
    heard: list[str] = []

    def settings(*flags: str) -> dict[str, object]:
        args = build_parser().parse_args(["train", str(taught), "--out", "RUN", *flags])
        return _train_settings(args, heard.append)

    fast = settings("--preset", "fast")
    assert (fast["input_norm"], fast["epochs"], fast["image_size"]) == ("image", 7, 96) and "fps" not in fast
    assert {"input_norm", "epochs"} <= set(fast["from_recipe"])  # type: ignore[arg-type]
    assert heard == [
        "task cup's [recipe] over the fast preset: input_norm=image, epochs=7",
        "task cup is taught with 2 runs per policy (recipe.members): this trains one; train the others with other "
        "--seed values and join them with demotape ensemble",
    ]
    assert "members" not in fast  # a study field: `train` trains one run
    assert settings("--preset", "fast", "--input-norm", "fixed")["input_norm"] == "fixed"
    assert settings() == {}


def test_teleop_and_devices_as_a_user_meets_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("sdl2", reason="needs pysdl2 and pysdl2-dll")
    from demotape.robot.devices.gamepad import VirtualGamepad

    # No pad attached: one line that says what to do.
    proc = _run("teleop", "--out", str(tmp_path), "--minutes", "0.05", "--device-name", "No Such Pad")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == (
        "demotape teleop: error: no gamepad matching 'No Such Pad' is attached (seen: none); see `demotape devices`"
    )
    bad = tmp_path / "bad.toml"
    bad.write_text('[buttons]\nrecord = "a"\ndeadman = "a"\n')
    proc = _run("teleop", "--out", str(tmp_path), "--map", str(bad))
    assert proc.returncode == 2 and f"{bad}: buttons.deadman: button 'a' is already used" in proc.stderr
    pad = VirtualGamepad()  # SDL devices are per process: `devices` in this process sees it
    try:
        assert main(["devices", "--json"]) == 0
        found = json.loads(capsys.readouterr().out)
        assert {"name": "Virtual Controller"} in found["gamepad"] and found["spacemouse"] == []
        assert main(["devices"]) == 0
        assert '--device gamepad --device-name "Virtual Controller"' in capsys.readouterr().out
    finally:
        pad.detach()


def test_deploy_takeover_by_a_missing_device_is_one_line(tmp_path: Path) -> None:
    pytest.importorskip("sdl2", reason="needs pysdl2 and pysdl2-dll")
    policy = tmp_path / "model.pt"
    proc = _run("deploy", str(policy), "--out", str(tmp_path / "d"), "--takeover", "gamepad", "--workers", "2")
    assert proc.returncode == 2
    assert "a person taking over needs workers = 1" in proc.stderr.strip().splitlines()[-1]
