"""A live Rerun view of a session while it records (`teleop --view spawn|serve`, `deploy --view ...`).

It is a TickWriter observer: it runs on the writer thread after each tick is written and logs that tick
with the JPEG bytes the writer already encoded, so the 30 Hz control loop never waits for it. The entity
paths and blueprint are those of `demotape view`, so the live view and the saved one read the same.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demotape.recorder import Tick

from . import scene, sensors
from .errors import PlayerError
from .rr import rerun
from .session import CameraData, Series
from .view import ADVICE, LEARN, TWIST_AXES, log_static, session_blueprint, twist_path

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
        batch: plots, pose, arm and button are sent every `batch` ticks (10: three updates a second); frames
            as they come.
        task: the session's task spec (`Task.to_dict()`) whose objects are drawn; None draws the cup task's.
        learning: a learner runs beside the session (`--learn`): the layout adds its curve and advice panels,
            which `learned` fills.
    """

    def __init__(
        self,
        mode: str,
        name: str = "demotape live",
        workspace: dict[str, Any] | None = None,
        grpc_port: int | None = None,
        web_port: int | None = None,
        batch: int = 10,
        task: dict[str, Any] | None = None,
        learning: bool = False,
    ) -> None:
        if mode not in ("spawn", "serve"):
            raise PlayerError(f"live view mode must be spawn or serve, got {mode!r}")
        if task is not None:
            scene.session_task({"task_spec": task}, name)  # a bad spec fails here, not on the writer thread
        rr = self._rr = rerun()
        self.rec = rr.RecordingStream("demotape-live", recording_id=name)
        self.url: str | None = None
        self.web_url: str | None = None
        self._cameras = _task_cameras(task)
        bp = session_blueprint(learning, sensors=_task_layout(task, self._cameras))
        if mode == "spawn":
            self.rec.spawn(default_blueprint=bp)
        else:
            self.url = self.rec.serve_grpc(grpc_port=grpc_port, default_blueprint=bp)
            if web_port != 0:
                rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.url)
                self.web_url = f"http://localhost:{web_port or 9090}/?url={self.url}"
        self._workspace = workspace
        self._task = task
        self._static_done = False
        self._frame = 0
        self._target: tuple[float, float, float] | None = None
        self._pending: list[Tick] = []
        self.batch = batch
        self.ticks = 0
        self._last_stamp: int | None = None
        self._sensors_done = False
        self._placed: set[str] = set()

    def __call__(self, tick: Tick, jpeg: bytes | None) -> None:
        """Logs one tick (the TickWriter observer signature): the camera frame at once, the rest in batches
        of `batch` ticks through `send_columns` (a few calls per batch instead of a dozen per tick)."""
        rr, rec = self._rr, self.rec
        if not self._static_done:  # the camera's size comes with the first tick
            height, width = (224, 224) if tick.image is None else tick.image.shape[:2]
            meta: dict[str, Any] = {} if self._workspace is None else {"safety_workspace": self._workspace}
            if self._task is not None:
                meta["task_spec"] = self._task
            log_static(rec, meta, (width, height))
            self._static_done = True
        if jpeg is not None:
            rec.set_time("session_time", timestamp=tick.stamp * 1e-9)
            rec.set_time("frame", sequence=self._frame)
            self._frame += 1
            rec.log(scene.IMAGE, rr.EncodedImage(contents=jpeg, media_type="image/jpeg"))
        self._log_cameras(tick)
        self._pending.append(tick)
        self._last_stamp = tick.stamp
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
        joints = np.array([t.joints.position for t in ticks], dtype=np.float64)
        for body, (translation, quat) in scene.arm_transforms(joints).items():
            rec.send_columns(
                scene.arm_path(body),
                indexes=times,
                columns=rr.Transform3D.columns(translation=translation, quaternion=quat),
            )
        self._send_sensors(ticks, times)
        for t in ticks:
            if t.target is not None and t.target != self._target:
                rec.set_time("session_time", timestamp=t.stamp * 1e-9)
                rec.log("world/cup", rr.Transform3D(translation=list(t.target)))
                self._target = t.target
            for event in t.events:
                rec.set_time("session_time", timestamp=t.stamp * 1e-9)
                rec.log("events", rr.TextLog(f"{event.kind}: {event.message}", level="INFO"))

    def _sensors_static(self) -> None:
        if not self._sensors_done:
            sensors.log_sensors_static(self._rr, self.rec, (self._task or {}).get("tool"))
            self._sensors_done = True

    def _log_cameras(self, tick: Tick) -> None:
        """The other cameras' new frames, at their own stamps (placed where the task spec puts the camera)."""
        rr, rec = self._rr, self.rec
        for name, frame in tick.cameras.items():
            self._sensors_static()
            spec = self._cameras.get(name)
            if name not in self._placed:
                sensors.log_camera_static(rr, rec, CameraData(name, np.zeros(0, np.int64), [], None, spec))
                self._placed.add(name)
            rec.set_time("session_time", timestamp=frame.stamp_ns * 1e-9)
            path = f"{sensors.camera_path(name, spec)}/image"
            if frame.jpeg is not None:
                rec.log(path, rr.EncodedImage(contents=frame.jpeg, media_type="image/jpeg"))
            else:  # a rendered frame: sent as pixels (the writer's JPEG of it is not handed to observers)
                rec.log(path, rr.Image(frame.image))

    def _send_sensors(self, ticks: list[Tick], times: list[Any]) -> None:
        """The batch's wrench samples (each at its stamp) and the gripper's command and opening."""
        rr, rec = self._rr, self.rec
        samples = [s for t in ticks for s in t.wrench]
        if samples:
            self._sensors_static()
            stamps = np.array([s.stamp_ns for s in samples], dtype=np.int64)
            values = np.array([s.wrench for s in samples], dtype=np.float64)
            tip = sensors.tool_tip_m((self._task or {}).get("tool"))
            sensors.log_wrench(rr, rec, Series(stamps, values), _session_time, tip)
        for path, gripper in (
            (sensors.GRIPPER_COMMAND, [t.gripper_command for t in ticks]),
            (sensors.GRIPPER_OPENING, [t.gripper_opening for t in ticks]),
        ):
            if all(v is not None for v in gripper):
                self._sensors_static()
                rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=gripper))

    def _send_twists(self, source: str, times: list[Any], values: np.ndarray) -> None:
        rr = self._rr
        for k, axis in enumerate(TWIST_AXES):
            self.rec.send_columns(
                twist_path(axis, source), indexes=times, columns=rr.Scalars.columns(scalars=values[:, k])
            )

    def learned(self, checkpoint: dict[str, Any]) -> None:
        """Shows a learner's checkpoint (an entry of learn.json) at the latest tick's session time: its validation
        loss and, estimated in the sim, its success with the 90% interval, on the learning curve (also on a
        `demo_minutes` timeline), and the advice with its reason."""
        rr, rec = self._rr, self.rec
        if self._last_stamp is not None:  # also after the session's end (the last checkpoint comes then)
            rec.set_time("session_time", timestamp=self._last_stamp * 1e-9)
        rec.set_time("demo_minutes", duration=float(checkpoint["minutes"]) * 60.0)
        if checkpoint.get("val_loss") is not None:
            rec.log(f"{LEARN}/val_loss", rr.Scalars(float(checkpoint["val_loss"])))
        if checkpoint.get("trials"):
            lo, hi = checkpoint["interval_95"]
            rec.log(f"{LEARN}/success", rr.Scalars(checkpoint["successes"] / checkpoint["trials"]))
            rec.log(f"{LEARN}/success_95_low", rr.Scalars(float(lo)))
            rec.log(f"{LEARN}/success_95_high", rr.Scalars(float(hi)))
        level = "INFO" if checkpoint["advice"] == "enough" else "DEBUG"
        rec.log(ADVICE, rr.TextLog(f"{checkpoint['minutes']:g} min: {checkpoint['reason']}", level=level))
        rec.disable_timeline("demo_minutes")  # the ticks after it log on the session clock alone

    def warn(self, line: str) -> None:
        """Shows a warning (the camera monitor's: a rate drop, a freeze) in the events panel, at once."""
        self.rec.log("events/camera", self._rr.TextLog(line, level="WARN"))

    def close(self) -> None:
        """Sends what is buffered and flushes (a served stream stays up until the process exits)."""
        self.flush_batch()
        self.rec.flush()


def _session_time(stamps: np.ndarray) -> list[Any]:
    return [rerun().TimeColumn("session_time", timestamp=stamps.astype("datetime64[ns]"))]


def _task_cameras(task: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """The task spec's other cameras (`[[camera]]`) as the session metadata describes them, by name."""
    from demotape.robot.task.rig import CameraSpec

    out = {}
    for entry in (task or {}).get("camera", []):
        try:
            spec = CameraSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in entry.items()})
            out[spec.name] = {**spec.to_dict(), "optical_quat_xyzw": list(spec.optical_quat_xyzw())}
        except (TypeError, ValueError, AttributeError) as err:
            raise PlayerError(f"the task spec's [[camera]] entry {entry!r} is not a camera: {err}") from None
    return out


def _task_layout(task: dict[str, Any] | None, cameras: dict[str, dict[str, Any]]) -> sensors.Layout:
    """The sensors a live view's layout shows: those of the task spec (a robot's own are logged all the same)."""
    tool = (task or {}).get("tool") or {}
    return sensors.Layout(
        tuple((n, sensors.camera_path(n, c)) for n, c in sorted(cameras.items())),
        wrench="wrench" in (task or {}),
        gripper=tool.get("kind") == "gripper",
    )
