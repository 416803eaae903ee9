"""How a study's failed trials end: aimed near misses, runaways, the rest; per deployment folder and in all.

    python tools/failure_modes.py STUDY_DIR [--task cup-varied]

Reads every deploy report under STUDY_DIR (deploy/SHARD/seed-N/SET/report.json). A failed trial is an *aimed
near miss* when it ends within 10 cm of the target's axis with the camera tilted by about the angle that
points it at the goal point from there (within 5 degrees of atan(offset / standoff)): the target is centred
in the image, but seen from the side, so the policy has servoed the image and not the pose. A *runaway* ends
more than 10 cm off or tilted past 40 degrees. docs/results/varied/ says what the counts showed.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from collections import Counter
from pathlib import Path

from demotape.robot import load_task

NEAR_M = 0.10
AIM_TOL_DEG = 5.0
RUNAWAY_TILT_DEG = 40.0


def classify(offset_m: float, tilt_deg: float, standoff_m: float) -> str:
    """ "aimed", "runaway" or "other" for a failed trial's final offset from the axis and tilt."""
    if offset_m > NEAR_M or tilt_deg > RUNAWAY_TILT_DEG:
        return "runaway"
    if abs(tilt_deg - math.degrees(math.atan2(offset_m, standoff_m))) <= AIM_TOL_DEG:
        return "aimed"
    return "other"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("study", type=Path, help="a study directory (its deploy/ folder holds the reports)")
    parser.add_argument("--task", default=None, help="the task, for its goal standoff (default: the reports')")
    args = parser.parse_args()
    reports = sorted(args.study.glob("deploy/*/seed-*/*/report.json"))
    if not reports:
        raise SystemExit(f"no deploy reports under {args.study}/deploy/")
    total: Counter[str] = Counter()
    failed: list[tuple[float, float]] = []
    for path in reports:
        report = json.loads(path.read_text())
        standoff = load_task(args.task or report["task"]["name"]).goal.standoff_m
        trials = report["trials"]
        kinds = Counter(
            classify(t["final_offset_m"], t["final_tilt_deg"], standoff) for t in trials if not t["success"]
        )
        failed += [(t["final_offset_m"], t["final_tilt_deg"]) for t in trials if not t["success"]]
        total += kinds
        print(
            f"{path.parent.relative_to(args.study)}: {sum(kinds.values())} of {len(trials)} failed; "
            + ", ".join(f"{k} {kinds[k]}" for k in ("aimed", "runaway", "other"))
        )
    n = sum(total.values())
    print(f"all: {n} failed; " + ", ".join(f"{k} {total[k]} ({100 * total[k] / max(n, 1):.0f}%)" for k in total))
    if failed:
        offsets, tilts = zip(*failed, strict=True)
        median = f"{100 * statistics.median(offsets):.1f} cm off, {statistics.median(tilts):.1f} deg tilt"
        print(f"failed trials end at a median {median}")


if __name__ == "__main__":
    main()
