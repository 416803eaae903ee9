"""Benchmark: the teleop loop with a (virtual) gamepad and the live view on, against `record`'s loop with the
scripted teacher, in the same process; and the input-to-command latency.

Targets (issue #12): tick time of teleop + live view <= 1.2 x record's; an input event reaches the recorded
/teleop/twist within one tick (33 ms).

1. Tick time: both loops run N ticks as fast as they can (no pacing) at 224 px; a tick's time is its own
   work, observe to handing the tick to the writer (`LoopStats.tick_s`), median over the ticks. The gamepad is
   SDL's virtual controller, read through the same SDL calls as a real pad, its sticks moved every tick; the
   live view serves gRPC from the process (logging costs the same whether or not a viewer is connected).
2. Latency: a real-time teleop session; another thread moves the stick at random wall-clock times; for each
   move, the first recorded /teleop/twist that shows it, minus the move's time.

    python benchmarks/teleop_speed.py [--ticks 1800] [--latency-s 10]
"""

from __future__ import annotations

import argparse
import random
import statistics
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from demotape.player.live import LiveView
from demotape.recorder import SESSION_METADATA, LoopConfig, run_session, sim_session_metadata, sim_target
from demotape.recorder.teleop import TeleopConfig, teleop_session
from demotape.recorder.topics import SIM_TELEOP_TOPICS
from demotape.robot import GoalSpec, ScriptedTeacher, SimConfig, SimRobot, TeacherSource, load_workspace
from demotape.robot.devices.gamepad import DeviceState, Gamepad, VirtualGamepad


class MovingPad:
    """A Gamepad on a virtual controller whose left stick sweeps and whose deadman and record are held."""

    def __init__(self) -> None:
        self.virtual = VirtualGamepad()
        self.pad = Gamepad()
        self.tick = 0
        self.virtual.set_button("rightshoulder", True)

    @property
    def name(self) -> str:
        return self.pad.name

    def poll(self) -> DeviceState | None:
        self.virtual.set_axis("leftx", 0.8 * np.sin(self.tick / 30.0))
        self.virtual.set_button("a", self.tick == 5)
        self.tick += 1
        return self.pad.poll()

    def close(self) -> None:
        self.pad.close()
        self.virtual.detach()


def record_ticks(ticks: int, out: Path) -> np.ndarray:
    """record's loop: the scripted teacher on the sim, tick times [s]."""
    workspace = load_workspace()
    with SimRobot(SimConfig(), start_ns=time.time_ns()) as sim:
        teacher = ScriptedTeacher(sim, workspace, GoalSpec(), seed=0)
        meta = sim_session_metadata("teleop", sim, "bench", datetime.now(UTC), 0, workspace, GoalSpec())
        done = run_session(
            sim,
            TeacherSource(teacher),
            workspace,
            out / "record.mcap",
            SIM_TELEOP_TOPICS,
            {SESSION_METADATA: meta},
            LoopConfig(ticks),
            target=lambda: sim_target(sim),
        )
    return done.stats.tick_s


def teleop_ticks(ticks: int, out: Path, view: bool) -> tuple[np.ndarray, int]:
    """teleop's loop with the moving virtual pad (and the live view), tick times [s]."""
    live = LiveView("serve", "bench", load_workspace().to_dict(), web_port=0) if view else None
    config = TeleopConfig(out_dir=out, minutes=ticks / 30 / 60, realtime=False)
    pad = MovingPad()
    result = teleop_session(config, device=pad, observer=live)
    if live is not None:
        live.close()
    return result.stats.tick_s, 0 if live is None else live.ticks


def latency(seconds: float, out: Path) -> list[float]:
    """Input-to-command latencies [ms] of random stick moves during a real-time session."""
    pad = MovingPadStill()
    events: list[tuple[int, float]] = []
    stop = threading.Event()

    def mover() -> None:
        rng = random.Random(0)
        time.sleep(1.0)
        value = 0.0
        while not stop.is_set():
            time.sleep(rng.uniform(0.2, 0.5))
            value = 0.9 if value <= 0 else -0.9
            events.append((time.time_ns(), value))
            pad.virtual.set_axis("leftx", value)

    thread = threading.Thread(target=mover, daemon=True)
    thread.start()
    result = teleop_session(TeleopConfig(out_dir=out, minutes=seconds / 60, realtime=True), device=pad)
    stop.set()
    thread.join()
    stamps, vx = [], []
    with open(result.path, "rb") as f:
        for _, _, m, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/teleop/twist"]
        ):
            stamps.append(m.log_time)
            vx.append(msg.twist.linear.x)
    s, v = np.array(stamps), np.array(vx)
    out_ms = []
    for t, value in events[:-1]:
        after = np.flatnonzero((s >= t) & (np.sign(v) == np.sign(value)))
        if len(after):
            out_ms.append((s[after[0]] - t) / 1e6)
    return out_ms


class MovingPadStill(MovingPad):
    """The virtual pad with the deadman held and the stick left where the mover thread puts it."""

    def poll(self) -> DeviceState | None:
        return self.pad.poll()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=1800)
    parser.add_argument("--latency-s", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    ratios: dict[str, list[float]] = {"teleop": [], "teleop + live view": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            base = float(np.median(record_ticks(args.ticks, Path(tmp)))) * 1e3
            (Path(tmp) / "record.mcap").unlink()
            line = [f"run {k + 1}: record {base:.2f} ms/tick"]
            for label, view in (("teleop", False), ("teleop + live view", True)):
                sub = Path(tmp) / f"{label}-{k}".replace(" ", "_").replace("+", "")
                times, logged = teleop_ticks(args.ticks, sub, view)
                ms = float(np.median(times)) * 1e3
                ratios[label].append(ms / base)
                line.append(
                    f"{label} {ms:.2f} ms/tick ({ms / base:.2f}x)" + (f", {logged} ticks logged" if view else "")
                )
            print("; ".join(line), flush=True)
        for label, r in ratios.items():
            runs = ", ".join(f"{x:.2f}" for x in r)
            print(f"{label} / record tick time: median {statistics.median(r):.2f}x (runs: {runs}; target <= 1.2)")
        ms = latency(args.latency_s, Path(tmp) / "latency")
        print(
            f"input-to-command latency over {len(ms)} stick moves: median {statistics.median(ms):.1f} ms, "
            f"max {max(ms):.1f} ms (one tick = 33.3 ms)"
        )


if __name__ == "__main__":
    main()
