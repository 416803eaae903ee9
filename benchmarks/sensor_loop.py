"""Benchmark: the 30 Hz loop of a dynamic scene with two cameras and the wrist wrench (issue #44).

Targets: the loop's tick at most 1.3 x bare MuJoCo stepping + rendering of the same scene, in the same run; a
20-minute two-camera dynamic recording by the scripted teacher in at most 5 minutes of wall time; the recorder's
peak RSS growing at most 10% from the session's second minute to its last.

1. Tick time: `record_session` of the task (default examples/tasks/touch.toml: a probe, the wrist wrench at
   125 Hz, a world camera beside the wrist camera, both 224 px) for `--ticks`; a tick's time is its own work,
   observe to handing the tick to the writer (`LoopStats.tick_s`; JPEG encoding and writing run on the writer's
   thread, on the other core). The baseline, in the same process on the same compiled world: per tick, mj_step
   to the tick's time (16 or 17 steps of 2 ms) and one render of each camera with mujoco.Renderer, nothing
   else. Medians over the ticks; the ratio is the target.
2. Wall time and memory: a `--minutes` (default 20) recording of the same task, its wall time, and the
   process's resident memory sampled each second: its peak over the second minute and over the last.

    python benchmarks/sensor_loop.py [--task examples/tasks/touch.toml] [--ticks 900] [--minutes 20]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

os.environ.setdefault("MUJOCO_GL", "egl")

from demotape.recorder import RecordConfig, record_session
from demotape.robot import SimConfig, SimRobot, load_task

HERE = Path(__file__).resolve().parent
DEFAULT_TASK = HERE.parent / "examples" / "tasks" / "touch.toml"


def bare_ticks(task_path: Path, ticks: int) -> np.ndarray:
    """Bare MuJoCo on the task's compiled world: per tick, mj_step to the tick's time and a render of each
    camera (the wrist camera and the task's others), tick times [s]."""
    import mujoco

    task = load_task(str(task_path))
    with SimRobot(SimConfig(), task=task) as sim:
        model, data = sim.model, mujoco.MjData(sim.model)
        mujoco.mj_forward(model, data)
        cameras = [("eye_in_hand", 224, 224)] + [(f"camera_{c.name}", c.height, c.width) for c in task.cameras]
        renderers = {}
        for name, h, w in cameras:
            r = mujoco.Renderer(model, h, w)
            for flag in (
                mujoco.mjtRndFlag.mjRND_SHADOW,
                mujoco.mjtRndFlag.mjRND_REFLECTION,
                mujoco.mjtRndFlag.mjRND_SKYBOX,
            ):
                r.scene.flags[flag] = 0
            renderers[name] = r
        out = np.zeros(ticks)
        for k in range(ticks):
            t0 = time.perf_counter()
            while data.time < (k + 1) / 30.0 - 1e-9:
                mujoco.mj_step(model, data)
            for name, r in renderers.items():
                r.update_scene(data, camera=name)
                r.render()
            out[k] = time.perf_counter() - t0
        for r in renderers.values():
            r.close()
    return out


class RssSampler:
    """The process's resident set size [bytes], sampled each `period_s` on a thread, with its wall time."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.samples: list[tuple[float, int]] = []
        self._stop = threading.Event()
        self._proc = psutil.Process()
        self._start = time.perf_counter()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(1.0):
            self.samples.append((time.perf_counter() - self._start, self._proc.memory_info().rss))

    def stop(self) -> list[tuple[float, int]]:
        self._stop.set()
        self._thread.join()
        return self.samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", type=Path, default=DEFAULT_TASK)
    parser.add_argument("--ticks", type=int, default=900)
    parser.add_argument("--minutes", type=float, default=20.0)
    args = parser.parse_args()
    print(f"CPU: {os.cpu_count()} cores; task {args.task}")
    with tempfile.TemporaryDirectory() as tmp:
        bare = bare_ticks(args.task, args.ticks)
        run = record_session(RecordConfig(out_dir=Path(tmp), minutes=args.ticks / 30 / 60, task=str(args.task)))
        assert run.loop is not None
        loop = run.loop.tick_s
        ratio = statistics.median(loop) / statistics.median(bare)
        print(
            f"tick: loop median {statistics.median(loop) * 1e3:.2f} ms, bare MuJoCo step + render "
            f"{statistics.median(bare) * 1e3:.2f} ms: {ratio:.2f}x (goal <= 1.3x)"
        )
        if args.minutes <= 0:
            return
        sampler = RssSampler()
        t0 = time.perf_counter()
        long = record_session(RecordConfig(out_dir=Path(tmp), minutes=args.minutes, task=str(args.task)))
        wall = time.perf_counter() - t0
        samples = sampler.stop()
        session_s = long.duration_s
        print(
            f"recording: {session_s / 60:.1f} min of session in {wall:.0f} s of wall time "
            f"({session_s / wall:.1f}x real time; goal: 20 min in <= 300 s), {os.path.getsize(long.path) / 1e6:.0f} MB"
        )
        per_min = [(t / wall * session_s, rss) for t, rss in samples]
        second = [rss for t, rss in per_min if 60 <= t < 120]
        last = [rss for t, rss in per_min if t >= session_s - 60]
        if second and last:
            growth = max(last) / max(second) - 1
            print(
                f"RSS: peak over the 2nd minute {max(second) / 2**20:.0f} MiB, over the last {max(last) / 2**20:.0f}"
                f" MiB: {growth * 100:+.1f}% (goal <= +10%)"
            )


if __name__ == "__main__":
    main()
