"""`demotape tasks`: the built-in tasks, one task's spec, and a check of spec files (docs/tasks.md).

A bad spec is its error lines on stderr, one per bad value, each naming the file, the key and what is valid
(the CLI's top level would join them into one line, so these commands print them themselves).
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path
from typing import Any

EXIT_BAD_SPEC = 1  # `tasks check`: some spec is bad (like `check` with findings)
EXIT_ERROR = 2  # `tasks` and `tasks show`: the task cannot be read, as every command's error


def register(sub: Any) -> None:
    """Adds `demotape tasks` and its subcommands."""
    p = sub.add_parser(
        "tasks",
        help="list the built-in tasks; show a task's spec; check spec files (docs/tasks.md)",
        description="A task is data: the scene, the target, the goal relative to it, the demo starts and the "
        "evaluation poses, in a TOML spec (docs/tasks.md). `demotape tasks` lists the built-in tasks, one line "
        "each; `show` prints a spec; `check` validates spec files. record, teleop, deploy, experiment and "
        "quickstart take one with --task NAME|FILE.",
    )
    tsub = p.add_subparsers(dest="tasks_command", metavar="COMMAND")
    ls = tsub.add_parser("list", help="the built-in tasks, one line each (the default)", description="Lists them.")
    ls.set_defaults(func=_list)
    show = tsub.add_parser(
        "show",
        help="print a task's spec TOML",
        description="Prints a built-in task's spec as shipped, or a spec file's text once it validates. A bad "
        "spec prints one line per bad value on stderr and exits 2.",
    )
    show.add_argument("task", metavar="NAME|FILE", help="a built-in task's name or a spec file (.toml)")
    show.set_defaults(func=_show)
    check = tsub.add_parser(
        "check",
        help="validate spec files (exit 1 if any is bad)",
        description="Validates each spec: `FILE: ok (task NAME, digest D)` on stdout (then, where the task has "
        "them, its physics, tool, wrench sensor and cameras), or its error lines on stderr (one per bad value, "
        "naming the file, the key and what is valid). Exit code 0 when every spec is good, 1 otherwise.",
    )
    check.add_argument("files", nargs="+", metavar="FILE", help="spec files (.toml) or built-in names")
    check.set_defaults(func=_check)
    p.set_defaults(func=_list)


def _report(err: Exception, args: argparse.Namespace) -> None:
    if args.debug:
        traceback.print_exc()
    for line in getattr(err, "lines", [str(err)]):
        print(line, file=sys.stderr)


def _list(args: argparse.Namespace) -> int:
    from demotape.robot.task.load import TaskError, builtin_names

    for name in builtin_names():
        try:
            task = _load(name)
        except TaskError as err:
            _report(err, args)
            return EXIT_ERROR
        print(f"{task.name}: {task.description}")
    return 0


def _load(ref: str) -> Any:
    """The task `ref`, its `[recipe]` checked against the study presets' fields too (`lab.task_recipe`)."""
    from demotape.lab.presets import task_recipe
    from demotape.robot.task.load import load_task

    task = load_task(ref)
    task_recipe(task)
    return task


def _show(args: argparse.Namespace) -> int:
    from demotape.robot.task.load import TaskError, builtin_text

    try:
        task = _load(args.task)
    except TaskError as err:
        _report(err, args)
        return EXIT_ERROR
    # load_task decides whether the argument is a built-in or a file; the task's source says which it took.
    builtin = task.source.removeprefix("builtin:")
    text = builtin_text(builtin) if builtin != task.source else Path(task.source).read_text()
    sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return 0


def _check(args: argparse.Namespace) -> int:
    from demotape.robot.task.load import TaskError

    bad = 0
    for ref in args.files:
        try:
            task = _load(ref)
        except TaskError as err:
            _report(err, args)
            bad += 1
            continue
        print(f"{ref}: ok (task {task.name}, digest {task.digest()}{_rig(task)})")
    return EXIT_BAD_SPEC if bad else 0


def _rig(task: Any) -> str:
    """What the task puts on and around the arm beyond the wrist camera, for the `check` line ("" for none)."""
    parts = ["dynamic"] if task.physics != "kinematic" else []
    if task.tool is not None:
        parts.append(f"tool {task.tool.kind}")
    if task.wrench is not None:
        parts.append(f"wrench {task.wrench.rate_hz:g} Hz")
    if task.cameras:
        parts.append("cameras " + ", ".join(["wrist", *(c.name for c in task.cameras)]))
    return "".join(f"; {p}" for p in parts)
