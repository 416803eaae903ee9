"""The `demotape` command line: parses arguments into a stage's config and calls one library function.

One module per room registers its subcommands (`robot`, `recorder`, `dataset`, `trainer`, `player`, `lab`;
`curate` and `tasks` beside them);
each derives its options from the stage's config dataclass (`_fields.py`). Every demotape error is a
`DemotapeError`: it becomes one line on stderr and exit code 2 (the traceback, with its chained causes, only
with --debug); Ctrl-C exits with 130 after the running stage has saved what it had.
"""

from __future__ import annotations

import argparse
import signal
import sys
import traceback
from collections.abc import Callable, Sequence

from demotape._version import __version__
from demotape.errors import DemotapeError

from . import curate, dataset, lab, player, recorder, robot, tasks, trainer
from ._fields import TASK_SPEC

EXIT_ERROR = 2
EXIT_INTERRUPTED = 130
ROOMS = (recorder, robot, tasks, dataset, curate, trainer, player, lab)  # the order `demotape --help` lists them

_EPILOG = """\
examples:
  demotape quickstart --out quickstart               the whole pipeline in a few minutes
  demotape record --out recordings --minutes 2      record a 2-minute scripted teleop session in the sim
  demotape teleop --out recordings --view spawn     drive the sim arm with a gamepad, watch it live
  demotape devices                                  the gamepads and SpaceMice demotape can see
  demotape tasks                                    the built-in tasks (docs/tasks.md); tasks show NAME prints one
  demotape tasks check my_task.toml                 validate a task spec: one line per bad value
  demotape info recordings/teleop-*.mcap            what a recording (or any MCAP file) holds
  demotape info FILE.mcap --json                    the same as one JSON object
  demotape recover FILE.mcap.part -o FILE.mcap      salvage a crashed or truncated recording
  demotape slice recordings/*.mcap --out shards     nested shards cup-4 ... cup-20 (the paper's Table I)
  demotape dataset info shards/cup-16               what a shard holds
  demotape check recordings/*.mcap --fix-suggest    a quality report, and the edits that would fix it
  demotape demos recordings/teleop-*.mcap           each demo: start, duration, speed, quality flags
  demotape demos drop SESSION.mcap 3 7              leave demos out (the recording is never rewritten)
  demotape train shards/cup-16 --out runs/cup-16    fit the paper's ResNet twist regressor
  demotape export runs/cup-16/model.pt --onnx p.onnx   export for deployment (checked against torch)
  demotape view SESSION.mcap --save session.rrd     the session in Rerun (--spawn opens a viewer)
  demotape replay SESSION.mcap --policy runs/cup-16/model.pt --out replay   policy vs teacher, offline
  demotape deploy runs/cup-16/model.pt --out trials  closed loop in the sim: 9 poses x 2 trials
  demotape deploy runs/cup-16/model.pt --out t --robot ur --robot-config lab.toml   one trial on a real UR arm

The file format is documented in docs/format.md; `demotape COMMAND --help` explains each command.
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `demotape` command (building it imports no heavy room)."""
    parser = argparse.ArgumentParser(
        prog="demotape",
        description="Robot learning from demonstration, centred on MCAP recordings.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"demotape {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks (with their causes) on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for room in ROOMS:
        room.register(sub)
    return parser


def _takes_task_spec(parser: argparse.ArgumentParser, command: str) -> bool:
    """Whether `command` has a `--task` option naming a task spec (metavar TASK_SPEC; `dataset export --task`
    takes a text): read off the parser, so a new command with such a flag is checked without a list to keep."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return any(
        "--task" in action.option_strings and action.metavar == TASK_SPEC for action in sub.choices[command]._actions
    )


def _check_recipe(task: str) -> None:
    """Refuses a task whose `[recipe]` names a field no study preset has, or a value it cannot take, before the
    command writes anything (the robot room reads the table; the study presets it changes are the lab's)."""
    from demotape.lab.presets import task_recipe

    task_recipe(task)


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the CLI; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(curate.default_subcommand(list(sys.argv[1:] if argv is None else argv)))
    if args.command is None:
        parser.print_help()
        return EXIT_ERROR
    # SIGTERM (a supervisor stopping us) ends a recording as cleanly as Ctrl-C does.
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        if getattr(args, "task", None) and _takes_task_spec(parser, args.command):
            _check_recipe(args.task)
        return func(args)
    except KeyboardInterrupt:
        print("demotape: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (DemotapeError, OSError) as err:
        if args.debug:
            traceback.print_exc()
        # One line whatever the message holds (a YAML or state-dict error quotes lines of its input).
        print(f"demotape {args.command}: error: {' '.join(str(err).split())}", file=sys.stderr)
        return EXIT_ERROR
