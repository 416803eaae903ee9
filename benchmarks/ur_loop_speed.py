"""Benchmark: the 30 Hz loop through UrRobot + OpenCVCamera, the camera's JPEG passed through against
decoded and re-encoded.

Without hardware: the arm is tests/robot/fake_rtde.py's fake controller, the camera a 640x480 MJPG video
file played at 30 fps (as a V4L2 camera in MJPG mode delivers). Prints, per mode, the loop rate, the loop's
tick time (observe, which waits for the next frame, to handing the tick to the writer; median and 99th
percentile: a tick over 1 / watchdog_hz lets the controller's watchdog stop the arm), the process CPU
time per tick (loop, camera reader and writer threads together) and the frames recorded, and the bare cost
of what pass-through saves: one cv2.imencode of a 640x480 frame at quality 90.

    python benchmarks/ur_loop_speed.py [--seconds 10] [--watchdog-hz 10]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the fake controller lives in tests/

from demotape.recorder import SESSION_METADATA, LoopConfig, robot_session_metadata, run_session, topics
from demotape.robot import CameraConfig, Command, OpenCVCamera, RtdeLink, Twist, UrConfig, UrRobot, load_workspace
from tests.robot.fake_rtde import FakeController

W, H, FPS = 640, 480, 30.0


class Steady:
    def act(self, obs: object) -> Command:
        return Command(teleop=Twist(0.01, 0.0, 0.0, 0.0, 0.0, 0.02), recording=True)


def write_video(path: Path, frames: int) -> None:
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (H // 8, W // 8, 3), dtype=np.uint8)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (W, H))
    for i in range(frames):  # a textured scene that moves, so JPEG has real work to do
        img = cv2.resize(np.roll(base, i, axis=1), (W, H), interpolation=cv2.INTER_LINEAR)
        writer.write(img)
    writer.release()


def session(video: Path, out: Path, passthrough: bool, seconds: float, watchdog_hz: float) -> dict[str, float | str]:
    camera = CameraConfig(str(video), W, H, FPS, jpeg_passthrough=passthrough)
    fake = FakeController()
    config = UrConfig("fake-ur", camera, tcp_pose=(0.0, 0.0, 0.031, 0.0, 0.0, 0.0), watchdog_hz=watchdog_hz)
    with UrRobot(config, OpenCVCamera(camera), link=RtdeLink(*fake.interfaces())) as robot:
        ws = load_workspace(None)
        meta = {SESSION_METADATA: robot_session_metadata("teleop", robot, uuid.uuid4().hex, datetime.now(UTC), ws)}
        cpu = time.process_time()
        done = run_session(
            robot, Steady(), ws, out / f"{uuid.uuid4().hex}.mcap", topics.TELEOP_TOPICS, meta,
            LoopConfig(round(seconds * FPS)),
        )  # fmt: skip
        cpu = time.process_time() - cpu
    s = done.stats
    return {
        "loop_hz": s.loop_hz,
        "tick_ms_median": 1e3 * float(np.median(s.tick_s)),
        "tick_ms_p99": 1e3 * float(np.percentile(s.tick_s, 99)),
        "cpu_ms_per_tick": 1e3 * cpu / s.ticks,
        "frames": done.frames,
        "ticks": s.ticks,
        "stopped": robot.fault.kind if robot.fault is not None else "no",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--watchdog-hz", type=float, default=10.0, help="the robot TOML's default: 10")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "cam.avi"
        write_video(video, round((args.seconds + 3) * FPS))
        cap = cv2.VideoCapture(str(video))
        ok, bgr = cap.read()
        cap.release()
        assert ok
        frame = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        t0 = time.perf_counter()
        for _ in range(50):
            cv2.imencode(".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
        encode_ms = (time.perf_counter() - t0) / 50 * 1e3
        print(f"bare cv2.imencode of one {W}x{H} frame at quality 90: {encode_ms:.2f} ms (what pass-through saves)")
        for passthrough in (True, False, True, False):  # interleaved: a noisy machine hits both alike
            r = session(video, Path(tmp), passthrough, args.seconds, args.watchdog_hz)
            print(
                f"jpeg pass-through {'on ' if passthrough else 'off'}: {r['loop_hz']:.1f} Hz, tick (with the wait "
                f"for the frame) {r['tick_ms_median']:.1f} ms median / {r['tick_ms_p99']:.1f} ms p99, "
                f"CPU {r['cpu_ms_per_tick']:.2f} ms per tick, {r['frames']}/{r['ticks']} frames, fault: {r['stopped']}",
                flush=True,
            )


if __name__ == "__main__":
    main()
