"""The live view: a teleop session served over gRPC (localhost only) arrives in a Rerun client as it records."""

from __future__ import annotations

import shutil
import signal
import socket
import subprocess
import time
import warnings
from pathlib import Path

import pytest

from demotape.player.live import LiveView
from demotape.recorder.teleop import TeleopConfig, teleop_session
from tests.robot.test_teleop import SCRIPT, ScriptedPad

pytest.importorskip("sdl2", reason="needs pysdl2 and pysdl2-dll (pip install 'demotape[teleop]')")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_served_session_streams_its_entities_to_a_client(tmp_path: Path) -> None:
    rerun = shutil.which("rerun") or str(Path(__import__("sys").executable).parent / "rerun")
    view = LiveView("serve", "live-test", grpc_port=_free_port(), web_port=0, learning=True)
    assert view.url is not None and "127.0.0.1" in view.url
    client_rrd = tmp_path / "client.rrd"
    # A Rerun client connected to the session's server before it starts, saving what it receives.
    client = subprocess.Popen(
        [rerun, "--connect", view.url, "--save", str(client_rrd)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        config = TeleopConfig(out_dir=tmp_path, minutes=60 / 30 / 60, realtime=False, camera_size=64)
        result = teleop_session(config, device=ScriptedPad(SCRIPT), observer=view)
        # Two checkpoints of a learner beside it (`--learn`): the curve and the advice panels.
        common = {"val_loss": 0.4, "successes": 15, "trials": 18, "interval_90": [0.64, 0.93]}
        view.learned({"minutes": 2.0, **common, "advice": "keep going", "reason": "success 15/18 ...: keep going"})
        view.learned({"minutes": 4.0, **common, "val_loss": None, "advice": "enough", "reason": "...: enough"})
        view.close()
        assert view.ticks == 60
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (not client_rrd.exists() or client_rrd.stat().st_size < 20_000):
            time.sleep(0.2)
        time.sleep(1.0)
    finally:
        client.send_signal(signal.SIGINT)
        try:
            client.wait(timeout=60)  # it flushes and exits in about a second; 20 s was not enough on a loaded machine
        except subprocess.TimeoutExpired:
            # Seen in two full-suite runs on this machine, never with the test alone: the client saved the stream
            # and did not exit. What it received is on disk (it writes as it receives): the rows below judge.
            client.kill()
            client.wait()
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a stream saved by a client has no footer; it is read by scanning
        for chunk in RrdReader(client_rrd).stream().to_chunks():
            rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    assert rows.get("/world/ee/camera/image") == result.frames == 60
    # 60 ticks plus the one static row that names and colours the series
    assert rows.get("/twist/vx/teleop") == 61 and rows.get("/world/arm/link3") == 60 and rows.get("/recording") == 61
    assert rows.get("/world/ee") == 60 and "/world/workspace" not in rows  # no workspace given here
    assert rows.get("/events", 0) >= 5  # device lost / back, demo start / end / start
    assert rows.get("/learn/curve/val_loss") == 1 and rows.get("/learn/curve/success") == 2
    assert rows.get("/learn/curve/success_90_low") == 2 and rows.get("/learn/advice") == 2
