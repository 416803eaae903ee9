"""Every flag agrees with its config field (type, default, choices), `--help` imports no heavy room, and every
demotape error is a DemotapeError whose cause `--debug` shows."""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import typing
from pathlib import Path
from typing import Any

import pytest

from demotape.cli import build_parser
from demotape.cli._fields import MISSING, _parts

HEAVY = ("torch", "mujoco", "rerun", "pyarrow", "cv2", "onnxruntime", "matplotlib", "rosbags", "mcap", "ray", "av")


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    found = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found[name] = sub
                found.update({f"{name} {k}": v for k, v in _subparsers(sub).items()})
    return found


COMMANDS = _subparsers(build_parser())
DERIVED = {name: sub for name, sub in COMMANDS.items() if sub.get_default("config_flags")}


def _sample(annotation: Any) -> tuple[str, type | tuple[type, ...]]:
    """A command-line value of the field's type and the type(s) it must parse to."""
    base, _ = _parts(annotation)
    if typing.get_origin(base) is typing.Literal:
        return str(typing.get_args(base)[0]), str
    if typing.get_origin(base) is tuple:
        item = typing.get_args(base)[0]
        return {float: ("4,8", tuple), str: ("a,b", tuple), int: ("0,1", tuple)}.get(item, ("a", Path))
    if typing.get_origin(base) is dict:  # FIELD=VALUE pairs (experiment --set)
        return "augment=true", dict
    return {int: ("3", int), float: ("2", float), Path: ("x", Path)}.get(base, ("x", str))


def test_the_commands_users_type_today_are_all_there() -> None:
    expected = {"record", "teleop", "devices", "info", "recover", "slice", "dataset", "dataset info", "train"}
    expected |= {"dataset export", "check", "demos"}
    expected |= {f"demos {c}" for c in ("list", "drop", "trim", "keep", "undo")}
    expected |= {"ensemble", "export", "view", "replay", "deploy", "quickstart", "experiment", "advise"}
    expected |= {"compare"}
    expected |= {"tasks", "tasks list", "tasks show", "tasks check"}
    assert set(COMMANDS) == expected
    derived = {"record", "teleop", "slice", "dataset export", "train", "replay", "deploy", "quickstart"}
    assert set(DERIVED) == derived | {"experiment", "check", "advise", "compare"}


@pytest.mark.parametrize("command", sorted(DERIVED))
def test_every_flag_agrees_with_its_config_field(command: str) -> None:
    parser = DERIVED[command]
    actions = {a.dest: a for a in parser._actions}
    checked = 0
    for cls, flags in parser.get_default("config_flags"):
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for flag in flags:
            field, action = fields[flag.field], actions[flag.field]
            default = field.default if field.default is not MISSING else MISSING
            if default is MISSING and field.default_factory is not MISSING:
                default = field.default_factory()
            base, _ = _parts(hints[flag.field])
            if flag.unset:
                assert action.default is None, f"{command} {flag.option()}: a preset-filled flag defaults to unset"
            elif default is not MISSING:
                got = flag.convert(action.default) if flag.convert else action.default
                assert got == default, f"{command} {flag.option()}: default {got!r} != {cls.__name__}.{field.name}"
            if base is bool:
                assert (action.type is None and action.nargs == 0) or isinstance(action, argparse.BooleanOptionalAction)
            else:  # a custom parser too must give the field's type (an int parser on a float field fails)
                text, want = _sample(hints[flag.field])
                value = action.type(text) if action.type else text
                value = flag.convert(value) if flag.convert and not action.nargs else value
                assert isinstance(value, want), f"{command} {flag.option()} parses {text!r} to {value!r}, not {want}"
            if typing.get_origin(base) is typing.Literal:
                assert tuple(action.choices or ()) == typing.get_args(base)
            assert action.help and "%" not in action.help.replace("%%", ""), f"{command} {flag.option()}: no help"
            checked += 1
    assert checked >= 5 or command in ("quickstart", "replay")


def test_correction_weight_is_the_float_its_field_is() -> None:
    args = build_parser().parse_args(["train", "SHARD", "--out", "RUN", "--correction-weight", "2.5"])
    assert args.correction_weight == 2.5


@pytest.mark.parametrize(
    "command",
    [
        "",
        "record",
        "teleop",
        "info",
        "slice",
        "dataset export",
        "train",
        "replay",
        "deploy",
        "experiment",
        "check",
        "demos drop",
        "tasks",
        "tasks check",
    ],
)
def test_help_imports_no_heavy_room(command: str) -> None:
    code = (
        "import sys\nfrom demotape.cli import main\n"
        f"try:\n    main({[*command.split(), '--help']!r})\nexcept SystemExit:\n    pass\n"
        f"print(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r}), file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "[]", f"`demotape {command} --help` imported {done.stderr}"


def test_every_room_error_is_a_demotape_error() -> None:
    from demotape import DemotapeError
    from demotape.dataset import DatasetError
    from demotape.lab import LabError
    from demotape.player import PlayerError
    from demotape.recorder import RecorderError
    from demotape.robot import RobotError
    from demotape.trainer import TrainerError

    for error in (DatasetError, LabError, PlayerError, RecorderError, RobotError, TrainerError):
        assert issubclass(error, DemotapeError)
    root = Path(__file__).resolve().parents[1]
    bare = [
        str(p.relative_to(root))
        for room in ("robot", "recorder", "dataset", "trainer", "player", "lab", "demotape")
        for p in (root / room).rglob("*.py")
        if "Error(Exception)" in p.read_text() and p.name != "errors.py"
    ]
    assert bare == []


def test_debug_shows_the_chained_cause(tmp_path: Path) -> None:
    """deploy re-raises the trainer's error as the lab's, `from` it: --debug shows both."""
    proc = subprocess.run(
        [sys.executable, "-m", "demotape", "--debug", "deploy", str(tmp_path / "none.pt"), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "TrainerError" in proc.stderr and "LabError" in proc.stderr
    assert "The above exception was the direct cause of the following exception" in proc.stderr


def test_experiment_takes_trials_per_pose() -> None:
    args = build_parser().parse_args(["experiment", "--out", "STUDY", "--trials", "6"])
    assert args.trials == 6
    assert build_parser().parse_args(["experiment", "--out", "STUDY"]).trials == 2  # the paper's protocol
