"""Benchmark: the force limit in a random-policy soak of the dynamic sim (issue #44).

A probe on the flange (20 cm, so the default workspace lets it reach the table) is driven by `RandomPoker`
(random top-speed twists, mostly down into the table and the cup) through the recorder's real loop
(`run_session`: the workspace's safety twist, the force limit's retreat, the session file) with
`[safety.force]` at 30 N. It prints the largest true contact force on the tool (MuJoCo's contacts, noise-free,
every 2 ms physics step), the limit, the one-tick allowance (measured first, with no limit:
`robot.sim.poke.one_tick_allowance_n`), the ticks over the limit plus the allowance, the retreats and the
`force_limit` events logged, the wall time and the tick time. Exit 1 if the limit plus the allowance was
passed or a retreat went unlogged.

    python benchmarks/force_soak.py [--minutes 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from demotape.recorder import LoopConfig, read_session, run_session, topics
from demotape.recorder.plan import robot_sensors
from demotape.robot import SimConfig, SimRobot, load_task, load_workspace
from demotape.robot.safety import ForceLimit
from demotape.robot.sim.poke import RandomPoker, one_tick_allowance_n, start_over_table
from demotape.robot.task.rig import ToolSpec, WrenchSpec
from demotape.robot.task.spec import Task

LIMIT = ForceLimit(max_force=30.0)
CONFIG = SimConfig(camera_width=32, camera_height=32)


def soak_task() -> Task:
    """The cup task, dynamic, with a 20 cm probe and the default wrist sensor."""
    cup = load_task("cup")
    return dataclasses.replace(cup, physics="dynamic", tool=ToolSpec("probe", length=0.2), wrench=WrenchSpec())


def soak(minutes: float, seed: int, out: Path) -> dict[str, float]:
    """Runs the soak; its numbers."""
    task = soak_task()
    with SimRobot(CONFIG, task=task) as sim:
        allowance = one_tick_allowance_n(sim, LIMIT)
    workspace = dataclasses.replace(load_workspace(None), force=LIMIT)
    ticks = round(minutes * 60 * CONFIG.rate_hz)
    start, cpu = time.perf_counter(), time.process_time()
    with SimRobot(CONFIG, start_ns=0, task=task, seed=seed) as sim:
        start_over_table(sim, clearance_m=0.03)
        poker = RandomPoker(sim, seed, LIMIT)
        sensors, _ = robot_sensors(sim)
        done = run_session(
            sim, poker, workspace, out / "soak.mcap", (*topics.TELEOP_TOPICS, *sensors), {}, LoopConfig(ticks)
        )
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    events = read_session(out / "soak.mcap", [topics.EVENTS]).topics[topics.EVENTS.name]
    logged = [s for s, p in zip(events.stamps, events.payloads, strict=True) if json.loads(p)["kind"] == "force_limit"]
    peaks = np.array(poker.peaks_n)
    return {
        "max_contact_n": float(peaks.max()),
        "limit_n": LIMIT.max_force,
        "allowance_n": allowance,
        "ticks": float(done.stats.ticks),
        "ticks_over_limit": float((peaks > LIMIT.max_force).sum()),
        "ticks_over_limit_plus_allowance": float((peaks > LIMIT.max_force + allowance).sum()),
        "retreats": float(len(poker.retreat_starts)),
        "force_limit_events": float(len(logged)),
        "retreats_unlogged": float(len(set(poker.retreat_starts) - {int(s) for s in logged})),
        "wall_s": wall,
        "cpu_s": cpu,
        "tick_ms": float(np.median(done.stats.tick_s) * 1e3),
    }


def tick_against_bare(ticks: int = 300) -> tuple[float, float]:
    """CPU ms per tick of a 224 px wrist + 224 px world camera dynamic sim with a gripper and the wrist sensor
    (observe: both renders, the wrench samples, the opening; command: IK, 16-17 steps, servo, sensor), and of
    bare MuJoCo doing the same steps and renders, in the same process."""
    import mujoco

    from demotape.robot import Twist
    from demotape.robot.task.rig import CameraSpec

    scene = CameraSpec("scene", "world", (1.0, 0.6, 0.6), (0.45, 0.0, 0.05))
    task = dataclasses.replace(soak_task(), tool=ToolSpec("gripper"), cameras=(scene,))
    rng = np.random.default_rng(0)
    twists = [Twist.from_array(rng.uniform(-1, 1, 6) * [0.05, 0.05, 0.05, 0.2, 0.2, 0.2]) for _ in range(ticks)]
    with SimRobot(SimConfig(), task=task) as sim:
        sim.observe()
        ticks_s, bare_s = [], []
        for block in range(6):  # interleaved blocks, the medians: a shared machine's load hits both alike
            start = time.process_time()
            for twist in twists[block::6]:
                sim.observe()
                sim.command(twist)
            ticks_s.append((time.process_time() - start) / len(twists[block::6]))
            start = time.process_time()
            for k in range(len(twists[block::6])):
                for _ in range(17 if k % 3 else 16):
                    mujoco.mj_step(sim.model, sim.data)
                sim.render()
                sim.render_camera("scene")
            bare_s.append((time.process_time() - start) / len(twists[block::6]))
        tick, bare = float(np.median(ticks_s)), float(np.median(bare_s))
    return tick * 1e3, bare * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=20.0, help="session-clock minutes of the soak")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        r = soak(args.minutes, args.seed, Path(tmp))
    print(f"soak: {args.minutes:g} min of sim time ({r['ticks']:.0f} ticks), seed {args.seed}")
    print(f"max contact force {r['max_contact_n']:.1f} N; limit {r['limit_n']:.1f} N", end="; ")
    print(f"one-tick allowance {r['allowance_n']:.1f} N")
    print(f"ticks over the limit {r['ticks_over_limit']:.0f}", end="; ")
    print(f"over limit + allowance {r['ticks_over_limit_plus_allowance']:.0f}")
    print(f"retreats {r['retreats']:.0f}; force_limit events logged {r['force_limit_events']:.0f}", end="; ")
    print(f"unlogged {r['retreats_unlogged']:.0f}")
    print(f"wall time {r['wall_s']:.1f} s (CPU {r['cpu_s']:.1f} s); median tick {r['tick_ms']:.2f} ms (32 px camera)")
    tick, bare = tick_against_bare()
    print(
        f"224 px two-camera dynamic tick {tick:.2f} ms against bare MuJoCo stepping + the same renders {bare:.2f} ms:",
        end=" ",
    )
    print(f"{tick / bare:.2f}x (goal <= 1.3x)")
    held = r["ticks_over_limit_plus_allowance"] == 0 and r["retreats_unlogged"] == 0
    print("force limit held" if held else "FORCE LIMIT PASSED")
    return 0 if held else 1


if __name__ == "__main__":
    sys.exit(main())
