"""A live Rerun view of a session while it records (`teleop --view spawn|serve`, `deploy --view ...`).

It is a TickWriter observer: it runs on the writer thread after each tick is written and logs that tick
with the JPEG bytes the writer already encoded, so the 30 Hz control loop never waits for it. The entity
paths and blueprint are those of `demotape view`, so the live view and the saved one read the same.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from demotape.recorder import Tick

from .errors import PlayerError
from .view import AXES, SOURCES, _log_workspace, _rr, blueprint

VIEW_MODES = ("spawn", "serve", "none")


class LiveView:
    """Streams ticks to a Rerun viewer.

    Args:
        mode: "spawn" (open a local viewer) or "serve" (a gRPC server in this process plus the web viewer, for
            a headless or remote machine; `url` and `web_url` say where).
        name: the recording's name (the session file's stem).
        workspace: the safety workspace as `Workspace.to_dict()`, drawn once.
        grpc_port: the gRPC port for "serve" (None: Rerun's default, 9876).
        web_port: the web viewer's HTTP port for "serve" (None: Rerun's default, 9090); 0 serves no web viewer.
        batch: plots, pose and button are sent every `batch` ticks (5: six updates a second); camera frames
            as they come.
    """

    def __init__(
        self,
        mode: str,
        name: str = "demotape live",
        workspace: dict[str, Any] | None = None,
        grpc_port: int | None = None,
        web_port: int | None = None,
        batch: int = 5,
    ) -> None:
        if mode not in ("spawn", "serve"):
            raise PlayerError(f"live view mode must be spawn or serve, got {mode!r}")
        rr = self._rr = _rr()
        self.rec = rr.RecordingStream("demotape_live", recording_id=name)
        self.url: str | None = None
        self.web_url: str | None = None
        bp = blueprint(f"{name} (live)")
        if mode == "spawn":
            self.rec.spawn(default_blueprint=bp)
        else:
            self.url = self.rec.serve_grpc(grpc_port=grpc_port, default_blueprint=bp)
            if web_port != 0:
                rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.url)
                self.web_url = f"http://localhost:{web_port or 9090}/?url={self.url}"
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log("recording", rr.SeriesLines(names=["record button"], colors=[(120, 120, 120)]), static=True)
        for source, colour in SOURCES.items():
            for group, names in AXES.items():
                shades = [[int(c * s) for c in colour] for s in (1.0, 0.7, 0.45)]
                self.rec.log(
                    f"twist/{group}/{source}",
                    rr.SeriesLines(names=[f"{source} {n}" for n in names], colors=shades),
                    static=True,
                )
        self.rec.log(
            "world/ee/axes",
            rr.Arrows3D(
                vectors=[[0.08, 0, 0], [0, 0.08, 0], [0, 0, 0.08]], colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)]
            ),
            static=True,
        )
        from demotape.robot._mjcf import CUP_HEIGHT_M, CUP_RADIUS_M

        self.rec.log(
            "world/cup/body",
            rr.Cylinders3D(
                lengths=[CUP_HEIGHT_M], radii=[CUP_RADIUS_M], centers=[[0, 0, CUP_HEIGHT_M / 2]], colors=[(217, 31, 26)]
            ),
            static=True,
        )
        if workspace is not None:
            _log_workspace(rr, self.rec, workspace)
        self._frame = 0
        self._cup: tuple[float, float, float] | None = None
        self._pending: list[Tick] = []
        self.batch = batch
        self.ticks = 0

    def __call__(self, tick: Tick, jpeg: bytes | None) -> None:
        """Logs one tick (the TickWriter observer signature): the camera frame at once, the rest in batches
        of `batch` ticks through `send_columns` (a few calls per batch instead of a dozen per tick)."""
        rr, rec = self._rr, self.rec
        if jpeg is not None:
            rec.set_time("session_time", timestamp=tick.stamp * 1e-9)
            rec.set_time("frame", sequence=self._frame)
            self._frame += 1
            rec.log("camera/image", rr.EncodedImage(contents=jpeg, media_type="image/jpeg"))
        self._pending.append(tick)
        self.ticks += 1
        if len(self._pending) >= self.batch or tick.events:
            self.flush_batch()

    def flush_batch(self) -> None:
        """Sends the buffered ticks' twists, button, pose, cup and events."""
        if not self._pending:
            return
        rr, rec, ticks = self._rr, self.rec, self._pending
        self._pending = []
        stamps = np.array([t.stamp for t in ticks], dtype=np.int64)
        times = [rr.TimeColumn("session_time", timestamp=stamps.astype("datetime64[ns]"))]
        series = {"teleop": [t.teleop for t in ticks], "safety": [t.safety for t in ticks]}
        series["applied"] = [t.applied for t in ticks]
        with_policy = [t.policy for t in ticks if t.policy is not None]
        for source, values in series.items():
            self._send_twists(source, times, np.asarray(values, dtype=np.float64))
        if len(with_policy) == len(ticks):
            self._send_twists("policy", times, np.asarray(with_policy, dtype=np.float64))
        rec.send_columns(
            "recording", indexes=times, columns=rr.Scalars.columns(scalars=[float(t.recording) for t in ticks])
        )
        poses = np.array([t.pose for t in ticks], dtype=np.float64)
        rec.send_columns(
            "world/ee",
            indexes=times,
            columns=rr.Transform3D.columns(translation=poses[:, :3], quaternion=poses[:, 3:7]),
        )
        for t in ticks:
            if t.cup is not None and t.cup != self._cup:
                rec.set_time("session_time", timestamp=t.stamp * 1e-9)
                rec.log("world/cup", rr.Transform3D(translation=list(t.cup)))
                self._cup = t.cup
            for event in t.events:
                rec.set_time("session_time", timestamp=t.stamp * 1e-9)
                rec.log("events", rr.TextLog(json.dumps({"kind": event.kind, "message": event.message}), level="INFO"))

    def _send_twists(self, source: str, times: list[Any], values: np.ndarray) -> None:
        rr = self._rr
        for group, cols in (("linear", values[:, :3]), ("angular", values[:, 3:])):
            self.rec.send_columns(f"twist/{group}/{source}", indexes=times, columns=rr.Scalars.columns(scalars=cols))

    def close(self) -> None:
        """Sends what is buffered and flushes (a served stream stays up until the process exits)."""
        self.flush_batch()
        self.rec.flush()
