"""Benchmark: a Gymnasium step of `demotape/cup-v0` against a deploy tick of the same scene.

Target (issue #48): the median `env.step` within 1.2x the median deploy tick. Both run the same trial (the
cup, its first default pose, trial 0, seed 0, the wrist camera at --camera-size, no stall rule) driven by the
same constant policy, so the policy costs nothing and what is timed is the loop: render, JPEG as recorded,
IK, safety, the session writer. A deploy tick is timed as the interval between the trial's successive policy
calls (one a tick: the whole tick, writer handoff included); a step as `env.step` through gymnasium.make's
wrappers, recorded to a session (`record_to`, as deploy always is) and not. Rounds alternate deploy and env so
the shared machine's slow spells fall on both.

    python benchmarks/gym_step.py [--camera-size 224] [--seconds 10] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from demotape.lab import DeployConfig, load_poses, run_trial

ACTION = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.05])  # a slow drift and turn: the arm moves, nothing stalls


class _Constant:
    """A policy of one twist that notes when it is called: successive calls are one tick apart."""

    meta: dict[str, Any] = {}  # noqa: RUF012 (no checkpoint: the cup task, as a pre-task checkpoint)

    def __init__(self) -> None:
        self.calls: list[float] = []

    def __call__(self, image: np.ndarray) -> np.ndarray:
        self.calls.append(time.perf_counter())
        return ACTION


def deploy_ticks_ms(out: Path, camera_size: int, seconds: float) -> list[float]:
    """One deploy trial's tick times [ms] (the intervals between its policy calls)."""
    config = DeployConfig(out / "model.pt", out, camera_size=camera_size, timeout_s=seconds, stall_s=None)
    policy = _Constant()
    run_trial(config, policy, load_poses("default")[0], 0)
    return list(np.diff(policy.calls) * 1e3)


def env_steps_ms(out: Path | None, camera_size: int, seconds: float) -> list[float]:
    """One episode's `env.step` times [ms], the same trial as `deploy_ticks_ms`'s."""
    import gymnasium as gym

    import demotape.gym  # noqa: F401 (registers the ids)

    env = gym.make("demotape/cup-v0", camera_size=camera_size, timeout_s=seconds, stall_s=None, record_to=out)
    env.reset(seed=0)
    times, done = [], False
    while not done:
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(ACTION)
        times.append((time.perf_counter() - start) * 1e3)
        done = terminated or truncated
    env.close()
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--camera-size", type=int, default=224)
    parser.add_argument("--seconds", type=float, default=10.0, help="session seconds per trial / episode")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    runs: dict[str, list[float]] = {"deploy tick": [], "env.step (recorded)": [], "env.step (not recorded)": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            runs["deploy tick"] += deploy_ticks_ms(Path(tmp) / f"deploy-{r}", args.camera_size, args.seconds)
            runs["env.step (recorded)"] += env_steps_ms(Path(tmp) / f"gym-{r}", args.camera_size, args.seconds)
            runs["env.step (not recorded)"] += env_steps_ms(None, args.camera_size, args.seconds)
    base = statistics.median(runs["deploy tick"])
    cpu = next(
        (ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines() if "model name" in ln),
        "?",
    )
    print(f"cup, {args.camera_size} px, {args.rounds} x {args.seconds:g} s at 30 Hz; {os.cpu_count()} cores, {cpu}")
    for name, times in runs.items():
        median = statistics.median(times)
        print(f"  {name:26s} median {median:6.2f} ms  mean {statistics.fmean(times):6.2f} ms  ({median / base:.2f}x)")
    worst = max(statistics.median(t) for n, t in runs.items() if n != "deploy tick") / base
    print(f"target: env.step <= 1.2x a deploy tick: {'met' if worst <= 1.2 else 'NOT met'} ({worst:.2f}x)")


if __name__ == "__main__":
    main()
