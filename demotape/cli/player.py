"""`demotape view` and `demotape replay`: playback in Rerun, and a policy replayed against the teacher."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from demotape.player.config import ReplayConfig

from ._fields import Flag, add_flags, values

REPLAY = (
    Flag("sessions", "sessions", nargs="+", convert=tuple, metavar="SESSION.mcap|SHARD_DIR"),
    Flag("policy", required=True, metavar="RUN/model.pt"),
    Flag("out_dir", "--out", metavar="OUT_DIR"),
    Flag("window_s", "--window", metavar="S"),
    Flag("top", metavar="K"),
    Flag("force"),
)


def register(sub: Any) -> None:
    """Adds the player room's commands."""
    p = sub.add_parser(
        "view",
        help="log a session, a deploy run or a study to Rerun with a default layout",
        description="Logs a session to Rerun: the camera (JPEG passed through) and, in the 3-D world, the arm from "
        "the joint states, the camera as a pinhole with its image, the end-effector path, cup and safety workspace; "
        "teleop/safety/applied/policy twists one plot per axis; the record button and demo boundaries; timelines "
        "session_time and frame. A session with more sensors adds every other camera as a pinhole at its pose, "
        "the wrist wrench (an arrow at the tool, 1 cm per N, and a plot per axis) and the gripper. "
        "With --policy the policy runs on every frame and its twist is shown beside the "
        "teacher's. A deploy --out directory shows every trial (failures first, paths coloured by outcome); an "
        "experiment --out directory its success curve and each shard's trials.",
    )
    p.add_argument("session", type=Path, metavar="SESSION.mcap|DIR")
    p.add_argument("--policy", type=Path, metavar="RUN/model.pt", help="also show this policy's twist per frame")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--save", type=Path, metavar="OUT.rrd", help="write an .rrd file (default: SESSION.rrd)")
    out.add_argument("--spawn", action="store_true", help="open a Rerun viewer")
    out.add_argument("--serve", action="store_true", help="serve over gRPC for a remote viewer (prints its URL)")
    p.set_defaults(func=_view)

    p = sub.add_parser(
        "replay",
        help="run a policy offline over recorded frames and compare it with the teacher",
        description="Runs the policy over every recorded (button-on) frame of the sessions (or over a shard "
        "directory's validation split) and writes OUT_DIR/report.json (per-axis MAE/RMSE, cosine similarity of "
        "the linear and angular parts, per demo, and the worst time windows), OUT_DIR/replay.rrd and "
        "OUT_DIR/policy.mcap (/policy/twist on the images' timestamps, to overlay on the recording).",
    )
    add_flags(p, ReplayConfig, REPLAY)
    p.set_defaults(func=_replay)


def _view(args: argparse.Namespace) -> int:
    # A deploy run's or a study's directory is the lab's view; lab.view hands a session file to the player's.
    from demotape.lab import view

    save = args.save
    if save is None and not (args.spawn or args.serve):
        path = args.session
        save = path.parent / f"{path.name}.rrd" if path.is_dir() else path.with_suffix(".rrd")
    out = view(args.session, policy_path=args.policy, save=save, spawn=args.spawn, serve=args.serve)
    if out is not None:
        print(out)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from demotape._console import print_replay
    from demotape.player import replay

    result = replay(ReplayConfig(**values(args, ReplayConfig)))
    print_replay(result.report)
    for path in (result.report_path, result.rrd_path, result.mcap_path):
        print(path)
    return 0
