"""`demotape demos` and `demotape check`: curating a session's demos (edits beside it, never in it) and the
quality report on sessions and shards before training."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from demotape.recorder.config import CheckConfig

from ._fields import Flag, add_flags, values

CHECK = tuple(Flag(name, metavar="X") for name in CheckConfig.__dataclass_fields__)
DEMOS_COMMANDS = ("list", "drop", "trim", "keep", "undo")
EXIT_FINDINGS = 1


def register(sub: Any) -> None:
    """Adds the curation commands (the recorder's edits, the dataset room's check)."""
    _register_demos(sub)

    p = sub.add_parser(
        "check",
        help="a quality report on sessions and shards before training (exit 1 with findings)",
        description="Checks sessions and shards for frozen camera frames, camera rate sags and gaps, timestamp "
        "jitter and stamps that go backwards, demo frames without a twist within 100 ms (the slicer's pairing "
        "rule), idle stretches inside demos, demos that are outliers in duration, path length or jerk, demos "
        "that never reached the goal (sim), and crashed sessions (no summary, no footer). A session's demo "
        "edits are applied first. Exit code 0 when clean, 1 with findings, 2 on unreadable input. The "
        "thresholds are the flags below (CheckConfig; teleop's live warnings use the same).",
    )
    p.add_argument("inputs", nargs="+", type=Path, metavar="SESSION|SHARD")
    add_flags(p, CheckConfig, CHECK)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument(
        "--fix-suggest",
        action="store_true",
        help="print the `demos drop/trim` commands that would remove what was found",
    )
    p.set_defaults(func=_check)


def _register_demos(sub: Any) -> None:
    p = sub.add_parser(
        "demos",
        help="list a session's demos; drop, trim, keep them or undo (edits beside the file, never in it)",
        description="`demotape demos SESSION...` lists the demos (index, start, duration, frames, mean speed, "
        "quality flags of `check`). drop, trim, keep and undo record an edit in SESSION's sidecar "
        "(NAME.edits.json, docs/format.md); the recording's bytes never change. slice, info, view, replay and "
        "check apply the edits.",
    )
    dsub = p.add_subparsers(dest="demos_command", metavar="COMMAND", required=True)
    ls = dsub.add_parser("list", help="the demos of sessions (the default)", description="Lists the demos.")
    ls.add_argument("sessions", nargs="+", type=Path, metavar="SESSION")
    ls.add_argument("--json", action="store_true", help="print one JSON object")
    ls.set_defaults(func=_demos_list)
    for op, text in (("drop", "leave demos out whole"), ("keep", "restore demos as recorded (drop and trim off)")):
        q = dsub.add_parser(op, help=text, description=f"{text[0].upper()}{text[1:]}.")
        q.add_argument("session", type=Path, metavar="SESSION")
        q.add_argument("demos", nargs="+", type=int, metavar="N")
        q.set_defaults(func=_demos_edit, op=op)
    q = dsub.add_parser(
        "trim",
        help="keep one window of a demo",
        description="Keeps the part of demo N from --start to --end seconds after its start (one trim per demo).",
    )
    q.add_argument("session", type=Path, metavar="SESSION")
    q.add_argument("demo", type=int, metavar="N")
    q.add_argument("--start", type=float, default=0.0, metavar="S", help="kept from S s after the demo's start")
    q.add_argument("--end", type=float, default=None, metavar="S", help="kept until S s after it (default: its end)")
    q.set_defaults(func=_demos_edit, op="trim")
    q = dsub.add_parser("undo", help="remove the last edit", description="Removes the session's last edit.")
    q.add_argument("session", type=Path, metavar="SESSION")
    q.set_defaults(func=_demos_undo)


def default_subcommand(argv: list[str]) -> list[str]:
    """`demotape demos SESSION...` is `demotape demos list SESSION...`."""
    k = next((i for i, a in enumerate(argv) if not a.startswith("-")), None)
    keep = (*DEMOS_COMMANDS, "-h", "--help")
    if k is not None and argv[k] == "demos" and k + 1 < len(argv) and argv[k + 1] not in keep:
        return [*argv[: k + 1], "list", *argv[k + 1 :]]
    return argv


def _demos_list(args: argparse.Namespace) -> int:
    from demotape._console import print_demos
    from demotape.dataset.check import check

    report = check(args.sessions)
    if args.json:
        print(json.dumps({"inputs": report.to_dict()["inputs"]}, indent=2))
    else:
        print_demos(report)
    return 0


def _demos_edit(args: argparse.Namespace) -> int:
    from demotape.recorder.curate import edit_session

    if args.op == "trim":
        log, edit = edit_session(args.session, "trim", (args.demo,), args.start, args.end)
        print(f"demo {args.demo} trimmed to {edit.start_s:g}-{edit.end_s:g} s; {log.path}", file=sys.stderr)
    else:
        log, edit = edit_session(args.session, args.op, tuple(args.demos))
        done = "dropped" if args.op == "drop" else "kept as recorded"
        print(f"demo {' '.join(map(str, edit.demos))} {done}; {log.path}", file=sys.stderr)
    print(log.path)
    return 0


def _demos_undo(args: argparse.Namespace) -> int:
    from demotape.recorder.curate import undo_edit

    log, edit = undo_edit(args.session)
    print(f"undid {edit.op} of demo {' '.join(map(str, edit.demos))}; {len(log.edits)} edits left", file=sys.stderr)
    print(log.path)
    return 0


def _check(args: argparse.Namespace) -> int:
    from demotape._console import print_check
    from demotape.dataset.check import check, fix_commands

    report = check(args.inputs, CheckConfig(**values(args, CheckConfig)))
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print_check(report)
    if args.fix_suggest and not args.json:
        for line in fix_commands(report):
            print(line)
    return 0 if report.clean else EXIT_FINDINGS
