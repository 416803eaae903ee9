"""How would another stall rule have ended these trials? Replays the stall rule (lab/stall.py) on the camera
poses recorded in deploy trial sessions, for a few settings, without rerunning anything.

A sim trial's trajectory does not depend on the rule until the rule ends it, so from a deployment's sessions
(written with any rule, or `--stall none`) this says, for each setting:

- `false stalls`: trials that reached the goal but would have been ended before it (a setting with any is
  wrong for this policy);
- `ended`: failed trials the setting ends, and the session seconds the failed trials would take in all
  (a trial the recorded rule ended sooner keeps its recorded end: a looser setting ends it no later).

    python tools/stall_replay.py studies/varied-A/deploy/cup-varied-16/seed-0/*/ \\
        --setting 5:2:1 --setting 3:5:2 --setting 5:10:2

Each setting is WINDOW_S:MAX_MM:MAX_DEG. At-goal clearing is not replayed: a setting is judged on the ticks
before a success, where the camera was not yet held at the goal.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, NamedTuple

from demotape.lab.stall import StallWatch
from demotape.recorder import read_session
from demotape.recorder.topics import EE_POSE
from demotape.robot import Pose


class _Trial(NamedTuple):
    poses: list[Pose]  # the camera flange's, one a control tick
    outcome: dict[str, Any]  # demotape.summary's outcome
    rate_hz: float  # the session's control rate (demotape.session's rates)


def _trial(path: Path) -> _Trial:
    rec = read_session(path, (EE_POSE,), bad="raise")
    poses = [Pose(*row) for row in rec.topics[EE_POSE.name].values.tolist()]
    rate_hz = float(json.loads(rec.session["rates"])["control_hz"])
    return _Trial(poses, json.loads(rec.summary["outcome"]), rate_hz)


def _fires(trial: _Trial, window_s: float, max_mm: float, max_deg: float) -> int | None:
    """The tick (1-based, as the trial counts them) at which the setting ends the trial, or None."""
    watch = StallWatch(max(2, round(window_s * trial.rate_hz)), max_m=max_mm / 1000, max_deg=max_deg)
    for tick, pose in enumerate(trial.poses, start=1):
        if watch.still(pose):
            return tick
    return None


def _setting(text: str) -> tuple[float, float, float]:
    try:
        window_s, max_mm, max_deg = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a setting is WINDOW_S:MAX_MM:MAX_DEG (5:2:1), got {text!r}") from None
    if window_s <= 0 or max_mm <= 0 or max_deg <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: the window and both limits must be > 0")
    return window_s, max_mm, max_deg


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=Path, help="deployment folders (their deploy-*.mcap)")
    parser.add_argument("--setting", action="append", type=_setting, help="WINDOW_S:MAX_MM:MAX_DEG (repeatable)")
    args = parser.parse_args()
    files = sorted(p for folder in args.folders for p in folder.glob("deploy-*.mcap"))
    if not files:
        print(f"no deploy-*.mcap in {', '.join(map(str, args.folders))}", file=sys.stderr)
        return 1
    trials = [_trial(p) for p in files]
    failed = [t for t in trials if not t.outcome["success"]]
    recorded = sum(len(t.poses) / t.rate_hz for t in failed)
    print(
        f"{len(trials)} trials, {len(trials) - len(failed)} reached the goal, {len(failed)} failed "
        f"({sum('stalled_s' in t.outcome for t in failed)} ended by the recorded rule); "
        f"the failed ones took {recorded:.0f} s of session clock"
    )
    print("| window s | max mm | max deg | false stalls | failed trials ended | failed trials' session s |")
    print("|---|---|---|---|---|---|")
    for window_s, max_mm, max_deg in args.setting or [(5.0, 2.0, 1.0)]:
        false = sum(
            (tick := _fires(t, window_s, max_mm, max_deg)) is not None and tick < len(t.poses)
            for t in trials
            if t.outcome["success"]
        )
        ended, seconds = 0, 0.0
        for t in failed:
            tick = _fires(t, window_s, max_mm, max_deg)
            ended += tick is not None
            seconds += (tick or len(t.poses)) / t.rate_hz
        print(f"| {window_s:g} | {max_mm:g} | {max_deg:g} | {false} | {ended} of {len(failed)} | {seconds:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
