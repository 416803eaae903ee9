"""`demotape slice` and `demotape dataset info`: recordings into time-sliced shards, and a shard's summary."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from demotape.dataset.config import SliceConfig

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
    Flag("force"),
)


def register(sub: Any) -> None:
    """Adds the dataset room's commands."""
    p = sub.add_parser(
        "slice",
        help="slice recordings by demo minutes into nested training shards (Table I)",
        description="Builds one shard NAME-M per M in --minutes from demotape sessions and ROS 2 bags: every "
        "demo frame (record button on; in bags, every frame) whose demo clock is under M minutes, paired with "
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
