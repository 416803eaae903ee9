"""Benchmark: the recording loop with `--learn` beside it, against the same session without, in the same run.

Targets (issue #24): in a real-time `record --learn` of 16 demo minutes the loop keeps its rate: tick time p99
<= 33 ms and no stale ticks caused by the learner; the policy is ready <= 60 s after the last demo ends.

Both sessions are the same seeded scripted-teacher session paced to the wall clock (`--speed K` compresses
it K times: the learner then has K times less time than beside a person). A tick's time is its own work,
observe to handing the tick to the writer (`LoopStats.tick_s`, pacing excluded); "over period" counts ticks
whose own work outlasted the period (1/30 s over K), and the loop's wall time beside the session's shows
whether it fell behind the wall clock. The learner is the
one `record --learn` starts (lab.learn.LiveLearner), with its defaults unless given.

    python benchmarks/learn_loop.py [--minutes 16] [--speed 1] [--seed 0] [--out DIR] [--learn-epochs 5]
                                     [--no-estimate] [--no-baseline] [--holdout]

`--seed` seeds the whole run (the session, the learner's split, training and estimates); `--holdout` then
deploys the ready policy (the issue's second bar) and the whole session's last checkpoint on the task's
held-out poses (2 trials each).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from demotape.lab.config import DeployConfig, LearnConfig
from demotape.lab.deploy import deploy
from demotape.lab.learn import LEARN_JSON
from demotape.lab.live_learn import LiveLearner
from demotape.recorder import RecordConfig, record_session
from demotape.robot.config import TeacherConfig


def _session(out: Path, minutes: float, speed: float, seed: int, learner: LiveLearner | None) -> dict[str, Any]:
    config = RecordConfig(
        out_dir=out, minutes=minutes, seed=seed, realtime=True, speed=speed, teacher=TeacherConfig(perturb=0.3)
    )
    start = time.perf_counter()
    result = record_session(
        config,
        observer=None if learner is None else learner.observer,
        opened=None if learner is None else learner.opened,
    )
    wall = time.perf_counter() - start
    assert result.loop is not None
    ticks_ms = result.loop.tick_s * 1e3
    period_ms = 1e3 / 30.0 / speed
    row = {
        "path": str(result.path),
        "ticks": int(result.loop.ticks),
        "tick_p50_ms": float(np.percentile(ticks_ms, 50)),
        "tick_p99_ms": float(np.percentile(ticks_ms, 99)),
        "tick_max_ms": float(ticks_ms.max()),
        "stale_ticks": int(result.loop.stale_ticks),
        "over_period_ticks": int(np.sum(ticks_ms > period_ms)),
        "loop_wall_s": float(result.loop.wall_s),
        "session_s": result.duration_s,
        "wall_s": wall,
    }
    if learner is not None:
        learner.finish(result.path)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=16.0, help="session clock minutes (default 16)")
    parser.add_argument("--speed", type=float, default=1.0, help="the session's clock against the wall clock")
    parser.add_argument("--out", type=Path, default=None, help="keep the sessions and the learner here")
    parser.add_argument("--learn-epochs", type=int, default=LearnConfig.epochs)
    parser.add_argument("--no-estimate", action="store_true", help="the learner without closed-loop estimates")
    parser.add_argument("--no-baseline", action="store_true", help="only the session with the learner")
    parser.add_argument("--seed", type=int, default=0, help="seeds the session and the learner (default 0)")
    parser.add_argument("--holdout", action="store_true", help="deploy the ready policy on the held-out poses")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="learn-loop-"))
    rows = {}
    if not args.no_baseline:
        print(f"baseline: {args.minutes:g} min at {args.speed:g}x, no learner ...", flush=True)
        rows["baseline"] = _session(out / "baseline", args.minutes, args.speed, args.seed, None)
    print(f"with --learn: {args.minutes:g} min at {args.speed:g}x ...", flush=True)
    config = LearnConfig(
        out_dir=out / "learn", epochs=args.learn_epochs, estimate=not args.no_estimate, seed=args.seed, force=True
    )
    learner = LiveLearner(config, "cup", say=lambda line: print(line, flush=True))
    rows["learn"] = _session(out / "with-learn", args.minutes, args.speed, args.seed, learner)
    report = json.loads((out / "learn" / LEARN_JSON).read_text())
    for name, r in rows.items():
        print(
            f"{name:>8}: {r['ticks']} ticks, tick p50 {r['tick_p50_ms']:.2f} ms, p99 {r['tick_p99_ms']:.2f} ms, "
            f"max {r['tick_max_ms']:.1f} ms, stale {r['stale_ticks']}, over the period {r['over_period_ticks']}, "
            f"loop {r['loop_wall_s']:.0f} s for {r['session_s']:.0f} s of session"
        )
    if "baseline" in rows:
        ratio = rows["learn"]["tick_p99_ms"] / rows["baseline"]["tick_p99_ms"]
        print(f"tick p99 with the learner / without: {ratio:.2f}x")
    ready = report["ready"] or {}
    print(f"checkpoints at {[c['minutes'] for c in report['checkpoints']]}; advice: {report['advice']}")
    after = ready.get("after_last_demo_s")
    print(f"enough at {report['enough_at_minutes']} min; policy ready {after} s after the last demo")
    holdout = {}
    if args.holdout:
        # The ready policy (the bar) and the learner's last word, the whole session's checkpoint, where it differs.
        for name, policy in (("ready", ready.get("policy")), ("final", report.get("policy"))):
            if policy is None or any(h["policy"] == policy for h in holdout.values()):
                continue
            where = out / f"holdout-{name}"
            deployed = deploy(DeployConfig(Path(policy), where, trials=2, poses="holdout", seed=args.seed, force=True))
            holdout[name] = {"policy": policy, **deployed["overall"]}
            print(f"the {name} policy ({policy}) on the held-out poses: {deployed['overall']['successes']}/18")
    result = {"seed": args.seed, "speed": args.speed, "sessions": rows, "learn": report, "holdout": holdout}
    (out / "learn_loop.json").write_text(json.dumps(result, indent=2) + "\n")
    print(out / "learn_loop.json")


if __name__ == "__main__":
    main()
