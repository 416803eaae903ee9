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


def _wait_until_written(path: Path, least: int = 20_000, still_s: float = 1.5, limit_s: float = 30.0) -> None:
    """Until the client's file holds at least `least` bytes and has not grown for `still_s` (or `limit_s` passed)."""
    deadline = time.monotonic() + limit_s
    size, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        now = path.stat().st_size if path.exists() else -1
        if now != size:
            size, since = now, time.monotonic()
        elif size >= least and time.monotonic() - since >= still_s:
            return
        time.sleep(0.2)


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
        common = {"val_loss": 0.4, "successes": 15, "trials": 18, "interval_95": [0.64, 0.93]}
        view.learned({"minutes": 2.0, **common, "advice": "keep going", "reason": "success 15/18 ...: keep going"})
        view.learned({"minutes": 4.0, **common, "val_loss": None, "advice": "enough", "reason": "...: enough"})
        view.close()
        assert view.ticks == 60
        _wait_until_written(client_rrd)
    finally:
        client.send_signal(signal.SIGINT)
        try:
            client.wait(timeout=10)  # it exits in about a second when alone
        except subprocess.TimeoutExpired:
            # In full-suite runs the client saves the stream and then does not exit on SIGINT (this wait was 60 s
            # and ran out every time). What it received is on disk, written as it arrived and no longer growing:
            # the rows below judge it.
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
    assert rows.get("/learn/curve/success_95_low") == 2 and rows.get("/learn/advice") == 2
