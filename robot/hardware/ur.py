"""A real UR arm over RTDE (ur_rtde) with a wrist camera, implementing `robot.protocol.Robot`; optionally more
cameras (`cameras.CameraRig`: `Observation.cameras`) and the TCP wrench as the wrist force/torque sensor
(`wrench.WrenchSampler`: `Observation.wrench`).

Frames. The robot TOML's `tcp.pose` (the camera's hand-eye transform) is set as the controller's TCP, so
on this backend the end-effector frame `tool0` of the recording is the camera's optical frame: x image-right,
y image-down, z along the optical axis, as in the sim. The policy, the teacher and the safety layer speak
twists in that frame; `command` turns an end-effector twist (v, w) into the base-frame tool speed speedL wants
by rotating both parts with the TCP's orientation R (base <- TCP) read this tick: (R v, R w). The linear part
is the velocity of the TCP point (the camera), the angular part turns about it.

Time. The session clock is the wall clock (UNIX epoch [ns]); a frame is stamped when it arrives. The loop
runs at the camera's rate: `observe` blocks for the next frame.

Sensors. Each other camera runs on its own reader thread at its own rate; a tick takes each one's newest frame
without waiting. The wrench is sampled on its own thread at `wrench.rate_hz` (125 Hz or more: several
samples per tick), each sample stamped with the controller's time of the reading; `observe` hands over the
samples since the last observe (the first observe: those of the control period before its frame).

Faults. A protective stop, an emergency stop, another safety stop, a stopped control script (the watchdog
fired), a lost connection or a wrench that stops arriving (`wrench_lost`: the force limit would be blind)
latch: from that tick on `command` sends nothing and returns zero twist, one line is logged, and
`poll_events` hands the loop one Event, which it records on /events. The session keeps
recording (camera frames, the last known pose) until it ends; start a new one once the arm is cleared.
`close` always ends with speedStop and stopScript.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any, NamedTuple

import numpy as np

from ..arm import JOINT_NAMES
from ..command import Event
from ..errors import RobotError
from ..geometry import quat_xyzw_from_matrix, rotvec_to_matrix
from ..task.rig import CameraSpec
from ..types import JointState, Observation, Pose, Twist, WrenchSample, clamp_twist
from .camera import OpenCVCamera
from .cameras import CameraRig
from .ur_config import UrConfig
from .wrench import UrWrenchSpec, WrenchSampler, check_wrench_controller

log = logging.getLogger("demotape.robot.hardware.ur")

# UR safety modes (RTDE safety_mode) in which the arm may move: NORMAL and REDUCED.
_MOVING_SAFETY_MODES = (1, 2)
_INSTALL_HINT = "the UR backend needs ur_rtde: pip install 'demotape[ur]'"


class RtdeLink(NamedTuple):
    """The controller's interfaces: ur_rtde's RTDEControlInterface and RTDEReceiveInterface, and optionally
    a DashboardClient (serial number and model for the metadata)."""

    control: Any
    receive: Any
    dashboard: Any = None


def connect_rtde(host: str) -> RtdeLink:
    """Connects to a UR controller with ur_rtde (imported here: an optional extra).

    Raises:
        RobotError: ur_rtde is not installed, or the controller cannot be reached or refuses the script.
    """
    try:
        import rtde_control
        import rtde_receive
    except ImportError:
        raise RobotError(_INSTALL_HINT) from None
    try:
        receive = rtde_receive.RTDEReceiveInterface(host)
        control = rtde_control.RTDEControlInterface(host)
    except RuntimeError as err:
        raise RobotError(f"cannot connect to the UR controller at {host}: {err} (remote control on?)") from None
    dashboard = None
    try:
        import dashboard_client

        dashboard = dashboard_client.DashboardClient(host)
        dashboard.connect()
    except (ImportError, RuntimeError) as err:  # only the metadata misses it
        log.info("no dashboard connection to %s (%s): serial and model not recorded", host, err)
        dashboard = None
    return RtdeLink(control, receive, dashboard)


def pose_from_ur(values: Any) -> Pose:
    """A UR pose [x, y, z, rx, ry, rz] (rotation vector) as a Pose with quaternion (x, y, z, w)."""
    v = np.asarray(values, dtype=np.float64).reshape(6)
    q = quat_xyzw_from_matrix(rotvec_to_matrix(v[3:]))
    return Pose(*(float(x) for x in v[:3]), *(float(x) for x in q))


class UrRobot:
    """A UR arm and its wrist camera as one `Robot`.

    Args:
        config: the robot TOML.
        camera: the wrist camera (owned: closed by `close`).
        link: the controller's interfaces; None connects to `config.host` with ur_rtde.
        clock: the session clock [ns] (the wall clock).
        rig: the other cameras, open (owned: closed by `close`); None: none.

    Raises:
        RobotError: the controller cannot be reached or refuses a setting, or `[wrench]` is enabled and the
            controller gives no wrench (a CB3, an old ur_rtde, a malformed reading).
    """

    def __init__(
        self,
        config: UrConfig,
        camera: OpenCVCamera,
        link: RtdeLink | None = None,
        clock: Callable[[], int] = time.time_ns,
        rig: CameraRig | None = None,
    ) -> None:
        self.config = config
        self.camera = camera
        self.rig = rig if rig is not None else CameraRig()
        self._wrench: WrenchSampler | None = None
        self._wrench_since: int | None = None  # samples stamped after this are the next observe's [ns]
        self._clock = clock
        self._events: list[Event] = []
        self.fault: Event | None = None
        self._closed = False
        self._seq = -1
        self._rot = np.eye(3)
        self._frozen_since: float | None = None
        self._watchdog = False
        try:
            self.link = link if link is not None else connect_rtde(config.host)
            self._info = self._controller_info()
            self._setup()
            self._pose, self._joints = self._read_state()
            self._controller_s = float(self.link.receive.getTimestamp())
            if config.wrench.enabled:  # zeroed here, before the arm first moves
                check_wrench_controller(self.link.receive, self._info["polyscope"], self._where)
                self._wrench = WrenchSampler(self.link.receive, config.wrench, config.tcp_pose, clock, self._where)
            # The first observe waits for a frame taken after this point, not one from before the session.
            newest = camera.read(0.0)
            self._seq = newest.seq if newest is not None else -1
        except BaseException:
            if self._wrench is not None:
                self._wrench.close()
            camera.close()
            self.rig.close()
            raise

    # -- setup ----------------------------------------------------------------------------------------

    def _setup(self) -> None:
        c, ctl = self.config, self.link.control
        if not ctl.setTcp(list(c.tcp_pose)):
            raise RobotError(f"the controller refused tcp.pose {list(c.tcp_pose)} from {c.path}")
        if c.payload_mass_kg is not None:
            cog = list(c.payload_cog) if c.payload_cog is not None else [0.0, 0.0, 0.0]
            if not ctl.setPayload(c.payload_mass_kg, cog):
                raise RobotError(f"the controller refused payload {c.payload_mass_kg} kg at {cog} from {c.path}")

    def _arm_watchdog(self) -> None:
        # Armed with the first command, not at connect: from here on the controller stops the arm by itself
        # unless every tick kicks it, and the time spent opening the session file must not count.
        hz = self.config.watchdog_hz
        if not self.link.control.setWatchdog(hz):
            raise RobotError(f"the controller refused a {hz} Hz watchdog")
        self._watchdog = True

    def _controller_info(self) -> dict[str, str | None]:
        info: dict[str, str | None] = {"model": None, "serial": None, "polyscope": None}
        dash = self.link.dashboard
        if dash is None:
            return info
        for key, call in (("model", "getRobotModel"), ("serial", "getSerialNumber"), ("polyscope", "polyscopeVersion")):
            try:
                info[key] = str(getattr(dash, call)()).strip()
            except RuntimeError as err:
                log.info("dashboard %s failed: %s", call, err)
        model = info["model"]
        if model and self.config.model.lower() not in model.lower().replace(" ", ""):
            raise RobotError(
                f"{self.config.path}: robot.model is {self.config.model!r}, the controller reports {model!r}"
            )
        return info

    # -- protocol -------------------------------------------------------------------------------------

    @property
    def rate_hz(self) -> float:
        """Control rate [Hz]: the camera's frame rate."""
        return self.config.camera.fps

    @property
    def joint_names(self) -> tuple[str, ...]:
        """UR joint names in JointState order."""
        return JOINT_NAMES

    @property
    def cameras(self) -> tuple[CameraSpec, ...]:
        """The cameras other than the wrist camera (`[cameras.NAME]`): mount, pose, size, fovy, rate."""
        return self.rig.specs

    @property
    def has_wrench(self) -> bool:
        """True where `[wrench]` is enabled: `Observation.wrench` holds the TCP wrench's samples."""
        return self._wrench is not None

    @property
    def wrench_spec(self) -> UrWrenchSpec | None:
        """The wrench's rate, range, torque reference and zero (the metadata's `wrench`); None without it."""
        return None if self._wrench is None else self._wrench.spec()

    def now_ns(self) -> int:
        """The session clock: the wall clock [ns]."""
        return self._clock()

    def observe(self) -> Observation:
        """Waits for the next camera frame (at most 1.5 periods), then reads the TCP pose and joints, the other
        cameras' newest frames and the wrench samples since the last observe.

        A camera that sends nothing new returns its newest, older frame: the loop's stale-frame rule stops
        the arm. After a lost connection the last known pose and joints are reported.
        """
        frame = self.camera.read(1.5 / self.rate_hz, after_seq=self._seq)
        if frame is None:
            raise RobotError(f"camera {self.config.camera.source} has delivered no frame")
        self._seq = frame.seq
        if self._linked():
            self._checked(self._check_link)
        if self._linked():
            self._checked(self._read_latest_state)
        wrench = self._wrench_samples(frame.stamp_ns)
        cameras = self.rig.frames()
        return Observation(
            frame.stamp_ns, frame.image, self._pose, self._joints, jpeg=frame.jpeg, wrench=wrench, cameras=cameras
        )

    def command(self, twist: Twist) -> Twist:
        """Sends an end-effector-frame twist as speedL (base frame) with the configured acceleration.

        Returns:
            The twist sent, after the speed caps (non-finite: zero); zero once a fault has stopped the arm.
        """
        if self.fault is None:
            self._checked(self._check_link)
        if self.fault is None:
            self._checked(self._check_safety)
        if self.fault is not None:
            return Twist()
        applied = self.clamp_twist(twist)
        if not self._watchdog:
            self._arm_watchdog()
        xd = np.concatenate([self._rot @ applied.linear, self._rot @ applied.angular])
        ctl = self.link.control
        try:
            ok = ctl.speedL([float(v) for v in xd], self.config.linear_acceleration, 0.0)
            ctl.kickWatchdog()
        except RuntimeError as err:
            self._latch("connection_lost", f"speedL failed: {err}")
            return Twist()
        if not ok:  # say why where the controller tells us; else the bare refusal
            self._checked(self._check_link)
            if self.fault is None:
                self._checked(self._check_safety)
            self._latch("command_rejected", "the controller rejected speedL")
            return Twist()
        return applied

    def poll_events(self) -> list[Event]:
        """Events since the last call (faults), for the loop to record on /events."""
        out, self._events = self._events, []
        return out

    def close(self) -> None:
        """Stops the arm (speedStop), ends the control script (stopScript), releases the camera; idempotent."""
        if self._closed:
            return
        self._closed = True
        ctl = self.link.control
        try:
            try:
                ctl.speedStop(self.config.stop_deceleration)
            finally:
                ctl.stopScript()
        except RuntimeError as err:  # a dead link cannot be stopped from here; the watchdog has stopped it
            log.warning("UR %s: stopping over RTDE failed (%s); the watchdog stops the arm", self.config.host, err)
        finally:
            if self._wrench is not None:  # before the receive interface goes
                self._wrench.close()
            for iface in (self.link.receive, self.link.dashboard):
                if iface is not None and hasattr(iface, "disconnect"):
                    with contextlib.suppress(RuntimeError):
                        iface.disconnect()
            self.camera.close()
            self.rig.close()

    def __enter__(self) -> UrRobot:
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self.close()

    # -- backend-specific -----------------------------------------------------------------------------

    def clamp_twist(self, twist: Twist) -> Twist:
        """Caps the linear and angular parts at the TOML's speeds (direction kept); non-finite becomes zero."""
        return clamp_twist(twist, self.config.max_linear_speed, self.config.max_angular_speed)

    def metadata(self) -> dict[str, Any]:
        """The backend for the session metadata: name, controller model and serial (where the dashboard
        reports them), the robot TOML's values and the camera's settings as read back."""
        return {
            "backend": "ur_rtde",
            "robot": f"ur:{self.config.model}",
            "host": self.config.host,
            **self._info,
            "config": self.config.to_dict(),
            "camera": self.camera.settings(),
            **({"cameras": self.rig.settings()} if self.rig.specs else {}),
            **({"wrench": self._wrench.spec().to_dict()} if self._wrench is not None else {}),
        }

    # -- internals ------------------------------------------------------------------------------------

    @property
    def _where(self) -> str:
        return f"UR {self.config.host}"

    def _wrench_samples(self, frame_ns: int) -> tuple[WrenchSample, ...]:
        """The wrench samples since the last observe; a sampler that stopped latches `wrench_lost`."""
        sampler = self._wrench
        if sampler is None:
            return ()
        if sampler.error is not None and self._linked():
            self._latch("wrench_lost", f"the TCP wrench stopped arriving ({sampler.error})")
        if self._wrench_since is None:
            self._wrench_since = frame_ns - round(1e9 / self.rate_hz)
        samples = tuple(s for s in sampler.drain() if s.stamp_ns > self._wrench_since)
        if samples:
            self._wrench_since = samples[-1].stamp_ns
        return samples

    def _latch(self, kind: str, message: str) -> None:
        if self.fault is not None:
            return
        line = f"{self._where}: {message}; zero twist from now on, the session keeps recording"
        self.fault = Event(kind, line)
        self._events.append(self.fault)
        log.warning("%s", line)
        if kind != "connection_lost":
            with contextlib.suppress(RuntimeError):
                self.link.control.speedStop(self.config.stop_deceleration)

    def _linked(self) -> bool:
        return self.fault is None or self.fault.kind != "connection_lost"

    def _checked(self, check: Callable[[], None]) -> None:
        """Runs a read of the controller's state; ur_rtde raises RuntimeError when the link is gone."""
        try:
            check()
        except RuntimeError as err:
            self._latch("connection_lost", f"RTDE read failed: {err}")

    def _read_latest_state(self) -> None:
        self._pose, self._joints = self._read_state()

    def _check_link(self) -> None:
        ctl, rcv = self.link.control, self.link.receive
        if not (rcv.isConnected() and ctl.isConnected()):
            self._latch("connection_lost", "RTDE connection lost")
            return
        # A receive stream that stops advancing is a dead link too, even while the socket looks open.
        stamp = float(rcv.getTimestamp())
        now = time.monotonic()
        if stamp != self._controller_s:
            self._controller_s, self._frozen_since = stamp, None
        elif self._frozen_since is None:
            self._frozen_since = now
        elif now - self._frozen_since > 0.5:
            self._latch("connection_lost", f"controller timestamp stuck at {stamp:.3f} s for 0.5 s")

    def _check_safety(self) -> None:
        rcv = self.link.receive
        if rcv.isEmergencyStopped():
            self._latch("emergency_stop", "emergency stop")
        elif rcv.isProtectiveStopped():
            self._latch("protective_stop", "protective stop")
        elif (mode := int(rcv.getSafetyMode())) not in _MOVING_SAFETY_MODES:
            self._latch("safety_stop", f"safety mode {mode} (not normal or reduced)")
        elif not self.link.control.isProgramRunning():
            self._latch("script_stopped", "the RTDE control script stopped (watchdog, or stopped on the pendant)")

    def _read_state(self) -> tuple[Pose, JointState]:
        rcv = self.link.receive
        tcp = np.asarray(rcv.getActualTCPPose(), dtype=np.float64)
        q, qd = rcv.getActualQ(), rcv.getActualQd()
        if tcp.shape != (6,) or len(q) != 6 or len(qd) != 6 or not np.all(np.isfinite(tcp)):
            raise RobotError(f"UR {self.config.host} sent a malformed state: pose {tcp.tolist()}, q {list(q)}")
        self._rot = rotvec_to_matrix(tcp[3:])
        joints = JointState(JOINT_NAMES, tuple(float(v) for v in q), tuple(float(v) for v in qd))
        return pose_from_ur(tcp), joints
