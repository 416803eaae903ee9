"""Benchmark: the slicer's peak memory and wall time on an hour of two-camera sessions with the wrench.

Target (issue #44, "Memory stays flat"): `slice` of an hour of two-camera sessions at 224 px with the wrench
stays under 2 GB of peak RSS. The sessions are `tests/_sensors.py`'s sensor sim (the scripted teacher in the cup
scene, the wrist camera and a world camera `scene` both at 224 px, the scene camera at 15 Hz, a 125 Hz wrench
and the gripper). Recording an hour takes long on a small machine, so by default it records `--record-minutes`
of sessions and copies each file `--copies` times under a new session id (the messages copied byte for byte,
only the metadata's `session_id` changed) to make the hour; give `--inputs` to slice files of your own.
The slice runs in a child process; its peak RSS is the child's `ru_maxrss`.

    python benchmarks/slice_memory.py [--record-minutes 10] [--copies 6] [--minutes 60] [--inputs F.mcap ...]
        [--keep DIR]

Measured (2-core CPU shared with other jobs; `--record-minutes 10 --copies 6 --minutes 20,60`): 10 minutes
recorded in 179 s (5 sessions, 0.58 GB for the hour of 30 files: the sim's JPEGs are small), the slice of the
hour into cup-20 and cup-60 (20,994 rows, both cameras, the wrench, the gripper) peaked at 349 MB RSS in 37.9 s;
the slicer before #44 (the wrist camera only, every image held) peaked at 1450 MB on the same files in 36.8 s;
two hours (60 files) peaked at 420 MB in 100.7 s.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SIZE = 224
SESSION_MINUTES = 2.0  # each recorded session's length


def _record(out: Path, seconds: float, seed: int) -> Path:
    """One sensor session: the wrist and `scene` cameras at 224 px, the wrench and the gripper."""
    sys.path.insert(0, str(ROOT))
    from demotape.recorder.loop import LoopConfig
    from demotape.recorder.plan import SessionPlan, task_workspace
    from demotape.robot import ScriptedTeacher, SimConfig, TeacherSource, load_task
    from tests._sensors import SCENE_CAMERA, SensorSim

    camera = replace(SCENE_CAMERA, width=SIZE, height=SIZE)
    task = replace(load_task("cup"), cameras=(camera,))
    workspace = task_workspace(task, None)
    config = SimConfig(camera_width=SIZE, camera_height=SIZE)
    with SensorSim(config, start_ns=time.time_ns(), task=task) as sim:
        teacher = ScriptedTeacher(sim, workspace, task.goal, task.teacher_config(), seed=seed)
        plan = SessionPlan.new(out, "teleop").for_sim(sim, workspace, seed)
        done = plan.run(sim, TeacherSource(teacher), workspace, LoopConfig(round(seconds * config.rate_hz)))
    return done.path


def _copy(src: Path, dst: Path) -> Path:
    """`src` with a new session id: every message copied as stored, the metadata's `session_id` replaced."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        w = Writer(out)
        w.start(profile="ros2", library="slice_memory copy")
        for m in reader.iter_metadata():
            meta = dict(m.metadata)
            w.add_metadata(m.name, {**meta, "session_id": uuid.uuid4().hex} if "session_id" in meta else meta)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                sid = schemas[schema.id] if schema is not None else 0
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        w.finish()
    return dst


def _inputs(tmp: Path, record_minutes: float, copies: int) -> list[Path]:
    n = max(1, round(record_minutes / SESSION_MINUTES))
    print(f"recording {n} session(s) of {SESSION_MINUTES:g} min (two cameras at {SIZE} px, wrench, gripper)...")
    start = time.perf_counter()
    recorded = [_record(tmp / "rec", SESSION_MINUTES * 60.0, seed) for seed in range(n)]
    print(f"  recorded {n * SESSION_MINUTES:g} min in {time.perf_counter() - start:.0f} s")
    paths = list(recorded)
    for k in range(1, copies):
        paths += [_copy(p, tmp / f"copy{k}-{p.name}") for p in recorded]
    return paths


_CHILD = """
import sys, time, resource
from pathlib import Path
from demotape.dataset import SliceConfig, slice_sessions
paths = [Path(p) for p in sys.argv[3:]]
start = time.perf_counter()
shards = slice_sessions(SliceConfig(tuple(paths), Path(sys.argv[1]), tuple(float(m) for m in sys.argv[2].split(","))),
                        warn=lambda line: None)
print(time.perf_counter() - start, ";".join(f"{s.name}:{s.images}" for s in shards))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", nargs="*", type=Path)
    parser.add_argument("--record-minutes", type=float, default=10.0)
    parser.add_argument("--copies", type=int, default=6)
    parser.add_argument("--minutes", default="60", help="the shards' demo minutes, comma separated")
    parser.add_argument("--keep", type=Path, help="record into (and slice into) this directory, and keep it")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="slice_memory-") as tmp_dir:
        tmp = args.keep or Path(tmp_dir)
        paths = args.inputs or _inputs(tmp, args.record_minutes, args.copies)
        size = sum(p.stat().st_size for p in paths)
        shards = tmp / "shards"
        shutil.rmtree(shards, ignore_errors=True)
        child = [sys.executable, "-c", _CHILD, str(shards), args.minutes, *map(str, paths)]
        start = time.perf_counter()
        out = subprocess.run(child, check=True, capture_output=True, text=True).stdout.split()
        wall = time.perf_counter() - start
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # Linux: KiB
    recorded_s = float(out[0])
    print(f"inputs: {len(paths)} file(s), {size / 1e9:.2f} GB; shards: {out[1]}")
    print(f"slice wall time {recorded_s:.1f} s (child process {wall:.1f} s)")
    print(f"slice peak RSS {peak_mb:.0f} MB (goal < 2048 MB): {'ok' if peak_mb < 2048 else 'OVER'}")


if __name__ == "__main__":
    main()
