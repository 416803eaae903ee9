"""`demotape compare A B`: two deploy runs or two studies of one task, on the same trials, told apart (the lab's
command; lab/compare.py does the work)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from demotape.lab.config import DETECT, CompareConfig

from ._fields import Flag, add_flags, values

COMPARE = (
    Flag("a", "a", metavar="A"),
    Flag("b", "b", metavar="B"),
    Flag("shard", metavar="NAME"),
    Flag("minutes", metavar="M"),
    Flag("poses", metavar="SET"),
    Flag("conditions", metavar="SET|none"),
    Flag("seeds", metavar="S,S,..."),
    Flag("confidence", metavar="C"),
    Flag(
        "detect",
        metavar="D",
        help="the difference in success (a share: 0.05 is 5 points) to size 'N more trials' for when A and B came "
        f"out level; otherwise the observed difference (default {DETECT:g}, one trial in 18 of the paper's protocol)",
    ),
    Flag("seed"),
    Flag("reps", metavar="N"),
    Flag("other_task"),
)


def register(sub: Any) -> None:
    """Adds `compare`."""
    p = sub.add_parser(
        "compare",
        help="two deploy runs or two studies of one task on the same trials: which recipe did better",
        description="Pairs A's and B's trials by training seed, shard, pose set, condition, start pose and trial "
        "index (the same start and noise by construction) and refuses, naming the first difference, where they "
        "did not run the same trials. Prints the 2x2 table of paired outcomes, the exact McNemar test on the "
        "discordant pairs, the difference in success (B - A) with a bootstrap interval over training seeds and "
        "the trials within them, mean final offset and time to goal side by side, and a verdict: 'B is better' "
        "or 'A is better' where the interval leaves out 0 (and, with pairs, McNemar's p is under 1 - the "
        "confidence), else 'no difference shown' and about how many more "
        "trials (or training seeds) would show one. A study that kept only counts is compared from its counts, "
        "unpaired, and says so. Every shard both have, pooled, and each apart. Exit code 0 whatever the verdict; "
        "2 where A and B cannot be paired.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  demotape compare studies/shelf studies/shelf-mirror          two studies, every shard both have\n"
        "  demotape compare a/deploy b/deploy --json                    two deploy runs, for a script\n"
        "  demotape compare s1 s2 --minutes 16 --poses holdout          one shard's held-out poses\n",
    )
    add_flags(p, CompareConfig, COMPARE)
    p.add_argument(
        "--rule",
        metavar="FILE",
        type=Path,
        help="a decision rule to apply (lab/rule.py: adopt_if and the trials that decide); without it, the rule B "
        "stored before it ran (`experiment --rule`), if any. Prints the decision after the verdict",
    )
    p.add_argument("--json", action="store_true", help="print the comparison as one JSON object")
    p.set_defaults(func=_compare)


def _compare(args: argparse.Namespace) -> int:
    from demotape._console_compare import print_compare
    from demotape.lab.compare import compare
    from demotape.lab.rule import applied_rule

    config = CompareConfig(**values(args, CompareConfig))
    result = compare(config)
    decision = applied_rule(config, args.rule)
    if args.json:
        print(json.dumps({**result.to_dict(), "decision": decision and decision.to_dict()}, indent=2))
        return 0
    print_compare(result)
    if decision is not None:
        print(f"rule: {decision.rule}: {decision.sentence}: {'adopt' if decision.adopt else 'do not adopt'} B")
    return 0
