"""`demotape record`, `teleop`, `info`, `recover`: sessions to MCAP, and reading them back."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from demotape.recorder.config import RecordConfig, TeleopConfig
from demotape.robot.config import RobotSelection, TeacherConfig
from demotape.robot.devices.input_mapping import DEVICE_NAMES

from ._fields import TASK_SPEC, Flag, add_flags, positive_float, values
from .robot import ROBOT_FLAGS, WORKSPACE

RECORD = (
    Flag("out_dir", "--out", metavar="DIR"),
    Flag("minutes", parse=positive_float, metavar="M"),
    Flag("seed"),
    Flag("camera_size", metavar="N"),
    Flag("jpeg_quality", metavar="Q"),
    Flag("task", metavar=TASK_SPEC),
    WORKSPACE,
    Flag("realtime"),
    Flag("speed", parse=positive_float, metavar="K"),
    Flag("compression"),
)
# The learner beside a session (`--learn`): its own names, as `record` has its own out_dir and seed.
LEARN = (
    Flag("every_minutes", "--learn-every", parse=positive_float, metavar="M"),
    Flag("epochs", "--learn-epochs", metavar="N"),
    Flag("trials", "--learn-trials", metavar="N"),
    Flag("estimate", "--learn-estimate"),
)
TEACHER = (Flag("perturb", metavar="F"),)
TELEOP = (
    Flag("out_dir", "--out", metavar="DIR"),
    Flag("device", choices=tuple(DEVICE_NAMES)),
    Flag("device_name", metavar="NAME"),
    Flag("mapping", "--map", metavar="TOML"),
    Flag("minutes", parse=positive_float, metavar="M"),
    Flag("camera_size", metavar="N"),
    Flag("task", metavar=TASK_SPEC),
    WORKSPACE,
)


def register(sub: Any) -> None:
    """Adds the recorder room's commands."""
    _add_session_commands(sub)
    _add_file_commands(sub)


def _add_session_commands(sub: Any) -> None:
    """`record` and `teleop`: a session, the scripted teacher's or a person's, recorded to MCAP."""
    p = sub.add_parser(
        "record",
        help="record a scripted-teacher teleop session in the sim to MCAP",
        description="Records an M-minute (session clock) teleop session of the simulated eye-in-hand UR arm: "
        "the scripted teacher repositions the arm and the task's objects with the record button off, then "
        "servos the camera to the task's goal with it on (--task: the cup by default; `demotape tasks`). "
        "Every 30 Hz tick is captured. The file opens in Foxglove, Rerun (`rerun FILE.mcap`), rosbags and "
        "`ros2 bag`. The last line printed is the file's path. Sim only: the scripted teacher needs the sim's "
        "target pose; on a real arm a person teleoperates.",
    )
    add_flags(p, RecordConfig, RECORD)
    add_flags(p, TeacherConfig, TEACHER)
    add_learn_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_record)

    p = sub.add_parser(
        "teleop",
        help="a person drives the arm with a gamepad or SpaceMouse; records one session to MCAP",
        description="Records a teleop session driven by a person: the same world, safety workspace, 30 Hz loop "
        "and file contract as `record`, with a gamepad (SDL) or 3Dconnexion SpaceMouse (HID) as the command "
        "source. Press the record button to start a demonstration and again to end it; hold the deadman "
        "button to move (released: zero twist). A device that disappears commands zero twist at once and is "
        "picked up again when it returns. The session runs until --minutes or Ctrl-C; the last line printed "
        "is the file's path. Mappings and buttons: docs/teleop.md; see `demotape devices` for names.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  demotape devices                                  which gamepads and SpaceMice are attached\n"
        "  demotape teleop --out recordings --view spawn     drive with the first gamepad, watch live\n"
        "  demotape teleop --out rec --device spacemouse --minutes 10\n"
        "  demotape teleop --out rec --map my_pad.toml --view serve   headless: open the printed URL\n"
        "  demotape teleop --out rec --robot ur --robot-config lab.toml --camera /dev/video0   a real UR arm\n",
    )
    add_flags(p, TeleopConfig, TELEOP)
    add_view_mode_arguments(p)
    add_flags(p, RobotSelection, ROBOT_FLAGS)
    add_learn_arguments(p)
    p.set_defaults(func=_teleop)


def _add_file_commands(sub: Any) -> None:
    """`info` and `recover`: an MCAP file read back, summarised or salvaged into a new one."""
    p = sub.add_parser(
        "info",
        help="summarise an MCAP file (or a LeRobot dataset directory): duration, demos, topics, metadata",
        description="Reads every record of an MCAP file (no index needed, so files from any writer and "
        "truncated files work) and prints its duration, recorded (record-button on) time, number of demos, "
        "per-topic count, rate and largest gap, and the session metadata. Demo fields are null for files "
        "without a /teleop/recording topic. Given a LeRobot v3.0 dataset directory, prints its episodes, "
        "frames, fps, features, files, and whether `slice` takes its action as a twist.",
    )
    p.add_argument("file", type=Path, metavar="FILE.mcap|DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.set_defaults(func=_info)

    p = sub.add_parser(
        "recover",
        help="salvage a crashed or truncated recording into a valid, indexed MCAP",
        description="Copies every complete message (and the schemas, channels, metadata and attachments) of "
        "a truncated or crashed MCAP into a new, fully indexed file, and reports how many were kept and "
        "where the source broke. The source is never modified.",
    )
    p.add_argument("file", type=Path, metavar="BROKEN.mcap[.part]")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="FIXED.mcap",
        help="output file (default: x.mcap.part -> x.mcap, x.mcap -> x.recovered.mcap)",
    )
    p.add_argument("--force", action="store_true", help="overwrite the output if it exists")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_recover)


def add_view_mode_arguments(p: argparse.ArgumentParser) -> None:
    """`--view spawn|serve|none`: a live Rerun view while the session records (the live view takes no config)."""
    p.add_argument(
        "--view",
        choices=("spawn", "serve", "none"),
        default="none",
        help="live Rerun view while recording: spawn opens a viewer here; serve hosts gRPC + the web viewer "
        "for a headless or remote machine and prints the URL; none (default)",
    )
    p.add_argument("--grpc-port", type=int, default=None, metavar="PORT", help="gRPC port for --view serve")
    p.add_argument(
        "--web-port", type=int, default=None, metavar="PORT", help="web viewer port for --view serve (0: none)"
    )


def live_view(args: argparse.Namespace, name: str, workspace: Path | None, task: str | None = None) -> Any:
    """The live view the --view flags ask for, or None; it draws `workspace`, else the task's own."""
    if args.view == "none":
        return None
    from demotape.player.live import LiveView
    from demotape.robot import load_task, load_workspace

    shown = load_workspace(workspace) if workspace is not None or task is None else load_task(task).workspace()
    learning = bool(getattr(args, "learn", False))  # a learner beside the session: its panels too
    view = LiveView(args.view, name, shown.to_dict(), args.grpc_port, args.web_port, learning=learning)
    if view.url:
        print(f"live view: {view.web_url or view.url}  (or: rerun --connect {view.url})", file=sys.stderr)
    return view


def print_session(result: Any, interrupted: str) -> None:
    """A session's counts on stderr, then its path, the last line on stdout."""
    finishing = getattr(result, "finishing_s", 0.0)  # a scripted recording finishes the demo in progress
    print(
        f"{result.frames} frames, {result.duration_s:.1f} s, {result.demos} demos, "
        f"{result.recorded_s:.1f} s recorded"
        + (interrupted if result.interrupted else "")
        + (f" ({finishing:.1f} s past --minutes, to finish the demo in progress)" if finishing else ""),
        file=sys.stderr,
    )
    if result.discarded:
        print(
            f"discarded demos {', '.join(map(str, result.discarded))} (kept in the file, dropped in its "
            "edits: `demotape demos` lists them, `demotape demos keep` restores them)",
            file=sys.stderr,
        )
    print(result.path)


def terminal_keys() -> Any:
    """The discard keys (Backspace or d) of the terminal, when stdin is one; None otherwise."""
    if not sys.stdin.isatty():
        return None
    from demotape.recorder.discard import KeyPresses

    print("press Backspace (or d) to discard the latest demonstration", file=sys.stderr)
    return KeyPresses()


def add_learn_arguments(p: argparse.ArgumentParser) -> None:
    """`--learn` and the learner's options (LearnConfig), on a recording command."""
    from demotape.lab.config import LearnConfig

    p.add_argument(
        "--learn",
        action="store_true",
        help="train while recording: a policy every --learn-every demo minutes, each continuing the last, with "
        "an estimate and the advice 'keep going' / 'enough' (docs/lab.md, 'Learning while recording')",
    )
    p.add_argument("--learn-out", type=Path, metavar="DIR", help="the learner's directory (default: OUT/learn)")
    add_flags(p, LearnConfig, LEARN)


def start_learner(
    args: argparse.Namespace, out_dir: Path, seed: int, task: str | None, view: Any = None, sim: bool = True
) -> Any:
    """The learner process of `--learn` (None without it), its checkpoints shown in `view` too; without a sim
    its estimate is the validation curve alone. Refuses a bad setting before the session opens."""
    if not args.learn:
        return None
    from demotape._console import say_line
    from demotape.lab.config import LearnConfig
    from demotape.lab.learn import Learner
    from demotape.lab.live_learn import LiveLearner
    from demotape.robot import load_task

    given = values(args, LearnConfig)
    if not sim and given.get("estimate"):
        say_line("learn: no sim beside a real arm: the advice rests on the validation curve (--no-learn-estimate)")
        given["estimate"] = False
    config = LearnConfig(out_dir=args.learn_out or out_dir / "learn", seed=seed, **given)
    name = load_task(task).name
    Learner(config, name, [])  # refuses an earlier learner's directory here, not in the child
    return LiveLearner(config, name, say=say_line, on_checkpoint=None if view is None else view.learned)


def _record(args: argparse.Namespace) -> int:
    from demotape._console import progress_bar
    from demotape.recorder import record_session

    config = RecordConfig(**values(args, RecordConfig), teacher=TeacherConfig(**values(args, TeacherConfig)))
    learner = start_learner(args, config.out_dir, config.seed, config.task)
    keys = terminal_keys()
    try:
        with progress_bar("recording", unit="s", scale=1 / 30, enabled=not args.quiet) as update:
            result = record_session(
                config,
                progress=update,
                keys=keys,
                observer=None if learner is None else learner.observer,
                opened=None if learner is None else learner.opened,
            )
    except BaseException:
        if learner is not None:
            learner.stop()
        raise
    finally:
        if keys is not None:
            keys.close()
    print_session(result, " (interrupted)")
    if learner is not None and learner.finish(result.path) != 0:
        return 2
    return 130 if result.interrupted else 0


def _teleop(args: argparse.Namespace) -> int:
    from demotape._console import progress_bar, warn_line
    from demotape.recorder.monitor import chain
    from demotape.recorder.teleop import teleop_session
    from demotape.robot import load_task, open_robot, workspace_path

    arm = RobotSelection(**values(args, RobotSelection))
    given = values(args, TeleopConfig)
    workspace = workspace_path(arm.robot, arm.robot_config, given["workspace"], arm.camera)
    config = TeleopConfig(**{**given, "workspace": workspace})
    if config.task is not None:
        load_task(config.task)  # a bad spec is refused before a device, an arm or a file is opened
    robot = None if arm.robot == "sim" else open_robot(arm.robot, arm.robot_config, arm.camera)
    keys = learner = None
    try:
        view = live_view(args, "teleop", workspace, config.task)
        learner = start_learner(args, config.out_dir, 0, config.task, view, sim=robot is None)
        print("press the record button to start a demonstration, Ctrl-C to end the session", file=sys.stderr)
        keys = terminal_keys()

        def warn(line: str) -> None:
            warn_line(line)
            if view is not None:
                view.warn(line)

        with progress_bar("teleop", unit="s", scale=1 / 30, enabled=config.minutes is not None) as update:
            result = teleop_session(
                config,
                robot=robot,
                observer=chain(view, None if learner is None else learner.observer),
                progress=update,
                keys=keys,
                warn=warn,
                opened=None if learner is None else learner.opened,
            )
    except BaseException:
        if learner is not None:
            learner.stop()
        raise
    finally:
        if keys is not None:
            keys.close()
        if robot is not None:  # speedStop and the script's stop, also after Ctrl-C and SIGTERM
            robot.close()
    print_session(result, " (ended with Ctrl-C)")
    code = 0 if learner is None or learner.finish(result.path) == 0 else 2
    if view is not None:
        view.close()
    return code


def _info(args: argparse.Namespace) -> int:
    from demotape._console import print_info, print_lerobot

    if args.file.is_dir() and (args.file / "meta").is_dir():
        from demotape.dataset import describe_lerobot

        summary = describe_lerobot(args.file)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            print_lerobot(summary)
        return 0
    from demotape.recorder.info import inspect_mcap

    info = inspect_mcap(args.file)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print_info(info)
    return 0


def _recover(args: argparse.Namespace) -> int:
    from demotape.recorder.recover import default_output, recover

    report = recover(args.file, args.output or default_output(args.file), force=args.force)
    if args.json:
        edits = None if report.edits is None else str(report.edits)
        print(json.dumps({**report._asdict(), "output": str(report.output), "edits": edits}, indent=2))
        return 0
    where = (
        "source was complete" if report.source_complete else f"source broke at byte {report.broke_at}: {report.reason}"
    )
    print(f"kept {report.messages} messages ({where})", file=sys.stderr)
    for topic, n in sorted(report.per_topic.items()):
        print(f"  {topic}: {n}", file=sys.stderr)
    if report.dropped:
        print(f"  dropped {report.dropped} messages of undefined channels", file=sys.stderr)
    if report.edits is not None:
        print(f"  demo edits: {report.edits}", file=sys.stderr)
    print(report.output)
    return 0
