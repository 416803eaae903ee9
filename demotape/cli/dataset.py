"""`demotape slice`, `demotape dataset info` and `demotape dataset export`: recordings (and LeRobot datasets) into
time-sliced shards, a shard's summary, and a shard as a LeRobot dataset."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from demotape.dataset.config import ExportConfig, SliceConfig

from ._fields import Flag, add_flags, positive_float, values

SLICE = (
    Flag("inputs", "inputs", nargs="+", convert=tuple, metavar="INPUT"),
    Flag("out_dir", "--out", metavar="DIR"),
    Flag("minutes", metavar="M,M,..."),
    Flag("name"),
    Flag("fps", parse=positive_float, metavar="F"),
    Flag("image_topic", metavar="T"),
    Flag("twist_topic", metavar="T"),
    Flag("max_gap_s", "--max-gap", metavar="S"),
    Flag("val_fraction", metavar="X"),
    Flag("seed"),
    Flag("corrections"),
    Flag("extend", metavar="SHARD"),
    Flag("lerobot_action", metavar="KEY[:I,...]"),
    Flag("lerobot_image", metavar="KEY"),
    Flag("force"),
)
EXPORT = (
    Flag("shard", "shard", metavar="SHARD"),
    Flag("to"),
    Flag("out_dir", "--out", metavar="DIR"),
    Flag("images"),
    Flag("fps", metavar="N"),
    Flag("task", metavar="TEXT"),
    Flag("vcodec"),
    Flag("crf", metavar="Q"),
    Flag("force"),
)


def register(sub: Any) -> None:
    """Adds the dataset room's commands."""
    p = sub.add_parser(
        "slice",
        help="slice recordings by demo minutes into nested training shards (Table I)",
        description="Builds one shard NAME-M per M in --minutes from demotape sessions, ROS 2 bags and LeRobot "
        "v3.0 datasets: every demo frame (record button on; in bags, every frame; in LeRobot datasets, each "
        "episode is a demo) whose demo clock is under M minutes, paired with "
        "the teacher twist in force at its capture time. The demo clock is session-clock time from the first "
        "frame of the earliest input and keeps running while paused (repositioning counts as demo time, as in "
        "the paper); idle time between inputs counts up to --max-gap. See docs/dataset.md.",
    )
    add_flags(p, SliceConfig, SLICE)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_slice)

    p = sub.add_parser("dataset", help="inspect training shards", description="Inspect training shards.")
    dsub = p.add_subparsers(dest="dataset_command", metavar="COMMAND", required=True)
    info = dsub.add_parser(
        "info",
        help="a shard's manifest summary",
        description="Prints a shard's manifest summary after checking its files against it.",
    )
    info.add_argument("shard", type=Path, metavar="DIR")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=_dataset_info)
    export = dsub.add_parser(
        "export",
        help="write a shard as a LeRobotDataset v3.0 (one episode per demo)",
        description="Writes a shard as a LeRobotDataset v3.0 directory: one episode per demo (train demos, then "
        "validation demos, as LeRobot splits), the camera as observation.images.wrist (a video, or with --images "
        "the recorded JPEG bytes), action = the teacher twist (vx ... wz, end-effector frame), observation.state "
        "= the ee pose, the intervention flag, the task string. LeRobot needs timestamp = frame_index / fps at an "
        "integer fps: each demo is put on such a grid from its first frame, a slot keeping the frame captured "
        "nearest its time; frames are never invented or repeated, and what was left out is reported. See "
        "docs/dataset.md, 'LeRobot'.",
    )
    add_flags(export, ExportConfig, EXPORT)
    export.add_argument("--quiet", action="store_true", help="no progress bar")
    export.set_defaults(func=_dataset_export)


def _slice(args: argparse.Namespace) -> int:
    from demotape._console import print_table_one, stage_progress
    from demotape.dataset import slice_sessions

    config = SliceConfig(**values(args, SliceConfig), command=("demotape", *sys.argv[1:]))
    with stage_progress(enabled=not args.quiet) as update:
        shards = slice_sessions(config, progress=update)
    print_table_one(shards)
    return 0


def _dataset_info(args: argparse.Namespace) -> int:
    from demotape._console import print_shard
    from demotape.dataset import Shard

    summary = Shard(args.shard, verify=True).summary()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print_shard(summary)
    return 0


def _dataset_export(args: argparse.Namespace) -> int:
    from demotape._console import stage_progress
    from demotape.dataset import export_lerobot

    config = ExportConfig(**values(args, ExportConfig))
    with stage_progress(enabled=not args.quiet) as update:
        report = export_lerobot(config, progress=update)
    print(
        f"{report.episodes} episodes, {report.frames} frames at {report.fps} fps ({report.seconds:.1f} s), "
        f"camera {report.camera}; of the shard's {report.shard_frames} frames {report.left_out} left out by the "
        f"grid, the largest capture-time offset {report.max_offset_ms:.1f} ms",
        file=sys.stderr,
    )
    print(report.path)
    return 0
