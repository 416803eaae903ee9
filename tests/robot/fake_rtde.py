"""A fake UR controller for tests: the method names and signatures of ur_rtde's RTDEControlInterface,
RTDEReceiveInterface and DashboardClient (tests/robot/test_rtde_contract.py checks them against the installed
wheel), over a UR5e that really moves.

The arm is integrated lazily on every call, on the monotonic clock, in 2 ms steps (the controller's 500 Hz):
the commanded base-frame tool speed is approached at speedL's acceleration and turned into joint velocities
by damped least squares on the geometric Jacobian of the UR5e DH table demotape's sim uses
(`robot._mjcf.UR5E_DH`), with the active TCP offset. The watchdog stops the arm and the control script when
it is not kicked in time. The TCP wrench (`getActualTCPForce`: base frame, the torque about the TCP, or about
the flange with `force_point = "flange"`) is a constant `force_bias` plus, where `table` is set, a table top
pushing back on the TCP point like a spring once it is below the top. Faults are injected with
`FakeController.inject`: a protective stop, an emergency stop, a dropped connection; `latency_s` delays every
control command (a slow network or a stalled host).

This is a stand-in for tests without hardware, not a simulation of the controller's dynamics.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from demotape.robot import HOME_JOINTS
from demotape.robot.arm import UR5E_DH
from demotape.robot.geometry import axis_angle, rotvec_to_matrix

_MAX_STEPS = 40
_STEP_S = 0.002
NORMAL, PROTECTIVE_STOP, ROBOT_EMERGENCY_STOP = 1, 3, 7


def _transform(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, pos
    return t


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """The base frame and each joint frame after it (4x4), standard DH: Rz(q) Tz(d) Tx(a) Rx(alpha)."""
    frames = [np.eye(4)]
    for qi, row in zip(q, UR5E_DH, strict=True):
        c, s, ca, sa = np.cos(qi), np.sin(qi), np.cos(row.alpha), np.sin(row.alpha)
        step = np.array(
            [[c, -s * ca, s * sa, row.a * c], [s, c * ca, -c * sa, row.a * s], [0, sa, ca, row.d], [0, 0, 0, 1]]
        )
        frames.append(frames[-1] @ step)
    return frames


def tcp_transform(q: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """The TCP in the base frame: the flange (tool0) times the TCP offset pose [x, y, z, rx, ry, rz]."""
    return dh_frames(q)[-1] @ _transform(rotvec_to_matrix(tcp[3:]), tcp[:3])


def jacobian(q: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """6x6 geometric Jacobian of the TCP (linear rows first), base frame."""
    frames = dh_frames(q)
    p = tcp_transform(q, tcp)[:3, 3]
    cols = []
    for f in frames[:-1]:
        z, o = f[:3, 2], f[:3, 3]
        cols.append(np.concatenate([np.cross(z, p - o), z]))
    return np.array(cols).T


class FakeController:
    """The arm, its safety state and the log of every call the interfaces received."""

    def __init__(
        self,
        q: tuple[float, ...] = HOME_JOINTS,
        serial: str = "20235500042",
        model: str = "UR5e",
        polyscope: str = "URSoftware 5.15.0.1 (fake)",
    ) -> None:
        self.q = np.array(q, dtype=np.float64)
        self.qd = np.zeros(6)
        self.tcp = np.zeros(6)
        self.payload: tuple[float, list[float]] | None = None
        self.speed = np.zeros(6)  # current tool speed, base frame
        self.target = np.zeros(6)
        self.acceleration = 0.25
        self.safety_mode = NORMAL
        self.connected = True
        self.program_running = True
        self.watchdog_hz: float | None = None
        self.latency_s = 0.0
        self.serial, self.model, self.polyscope = serial, model, polyscope
        self.force_bias = np.zeros(6)  # base frame [N, N m], about the TCP
        self.table: tuple[float, float] | None = None  # (top z [m], stiffness [N/m]) under the TCP
        self.force_point = "tcp"  # the point the reported torque is about: "tcp" or "flange"
        self.calls: list[tuple[float, str, tuple[Any, ...]]] = []
        self.watchdog_tripped = False
        self._start = self._last = self._kick = time.monotonic()
        self._lock = threading.Lock()

    # -- injection ------------------------------------------------------------------------------------

    def inject(self, fault: str) -> None:
        """'protective_stop', 'emergency_stop' (the arm halts, the script stops) or 'connection_lost'."""
        with self._lock:
            self._advance()
            if fault == "connection_lost":
                self.connected = False
                return
            self.safety_mode = {"protective_stop": PROTECTIVE_STOP, "emergency_stop": ROBOT_EMERGENCY_STOP}[fault]
            self._halt()

    # -- the arm --------------------------------------------------------------------------------------

    def _halt(self) -> None:
        self.speed[:] = self.target[:] = 0.0
        self.qd[:] = 0.0
        self.program_running = False

    def _advance(self) -> None:
        now = time.monotonic()
        if self.watchdog_hz is not None and self.program_running:
            deadline = self._kick + 1.0 / self.watchdog_hz
            if now > deadline:
                self._integrate(max(deadline, self._last))
                self.watchdog_tripped = True
                self._halt()
        self._integrate(now)

    def _integrate(self, until: float) -> None:
        steps = int((until - self._last) / _STEP_S)
        if steps <= 0:
            return
        if not self.speed.any() and not self.target.any():  # at rest: nothing moves, nothing to integrate
            self._last += steps * _STEP_S
            self.qd[:] = 0.0
            return
        # 500 Hz while the host keeps up; after a stall, at most _MAX_STEPS longer steps (a loaded host must
        # not fall further behind integrating the time it lost).
        dt = _STEP_S if steps <= _MAX_STEPS else steps * _STEP_S / _MAX_STEPS
        for _ in range(min(steps, _MAX_STEPS)):
            self._last += dt
            step = np.clip(self.target - self.speed, -self.acceleration * dt, self.acceleration * dt)
            self.speed += step
            jac = jacobian(self.q, self.tcp)
            self.qd = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), self.speed)
            self.q += self.qd * dt

    def tcp_force(self) -> list[float]:
        """The external wrench on the tool, base frame: the bias plus the table's push on the TCP point."""
        wrench = self.force_bias.copy()
        t = tcp_transform(self.q, self.tcp)
        if self.table is not None:
            top, stiffness = self.table
            wrench[2] += stiffness * max(0.0, top - float(t[2, 3]))
        if self.force_point == "flange":  # the same wrench, its torque about the flange: + (p_tcp - p_flange) x f
            flange = dh_frames(self.q)[-1][:3, 3]
            wrench[3:] += np.cross(t[:3, 3] - flange, wrench[:3])
        return wrench.tolist()

    def tcp_pose(self) -> list[float]:
        t = tcp_transform(self.q, self.tcp)
        return [*t[:3, 3].tolist(), *axis_angle(t[:3, :3]).tolist()]

    def call(self, name: str, *args: Any) -> None:
        with self._lock:
            self.calls.append((time.monotonic(), name, args))
            self._advance()

    def names(self) -> list[str]:
        """Names of the calls received, in order."""
        return [name for _, name, _ in self.calls]

    def speedl_sent(self) -> list[tuple[float, list[float]]]:
        """(time, xd) of every speedL received."""
        return [(t, list(args[0])) for t, name, args in self.calls if name == "speedL"]

    def interfaces(self) -> tuple[FakeRTDEControlInterface, FakeRTDEReceiveInterface, FakeDashboardClient]:
        return FakeRTDEControlInterface(self), FakeRTDEReceiveInterface(self), FakeDashboardClient(self)


class FakeRTDEControlInterface:
    """ur_rtde's RTDEControlInterface, as far as demotape uses it (same names and parameters)."""

    def __init__(self, controller: FakeController) -> None:
        self._c = controller

    def _command(self, name: str, *args: Any) -> None:
        c = self._c
        if c.latency_s:
            time.sleep(c.latency_s)
        c.call(name, *args)
        if not c.connected:
            raise RuntimeError("RTDE control: connection to the robot lost")

    def isConnected(self) -> bool:
        self._c.call("isConnected")
        return self._c.connected

    def isProgramRunning(self) -> bool:
        self._c.call("isProgramRunning")
        return self._c.program_running

    def setTcp(self, arg0: list[float]) -> bool:
        self._command("setTcp", arg0)
        self._c.tcp = np.array(arg0, dtype=np.float64)
        return True

    def setPayload(self, arg0: float, arg1: list[float]) -> bool:
        self._command("setPayload", arg0, arg1)
        self._c.payload = (arg0, list(arg1))
        return True

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:
        self._command("setWatchdog", min_frequency)
        self._c.watchdog_hz, self._c._kick = float(min_frequency), time.monotonic()
        return True

    def kickWatchdog(self) -> bool:
        self._command("kickWatchdog")
        self._c._kick = time.monotonic()
        return self._c.program_running

    def speedL(self, xd: list[float], acceleration: float = 0.25, time: float = 0.0) -> bool:
        self._command("speedL", list(xd), acceleration, time)
        c = self._c
        if not c.program_running:
            return False
        c.target, c.acceleration = np.array(xd, dtype=np.float64), float(acceleration)
        return True

    def speedStop(self, a: float = 10.0) -> bool:
        self._command("speedStop", a)
        self._c.target[:] = 0.0
        self._c.speed[:] = 0.0  # the fake stops at once; the real arm decelerates at a
        return True

    def stopScript(self) -> None:
        self._command("stopScript")
        self._c.program_running = False


class FakeRTDEReceiveInterface:
    """ur_rtde's RTDEReceiveInterface, as far as demotape uses it. After a lost connection it keeps
    returning the last state it had, as ur_rtde's cached receive does."""

    def __init__(self, controller: FakeController) -> None:
        self._c = controller
        self._cache: dict[str, Any] = {}

    def _get(self, name: str, value: Any) -> Any:
        self._c.call(name)
        if self._c.connected:
            self._cache[name] = value()
        return self._cache[name]

    def isConnected(self) -> bool:
        self._c.call("isConnected")
        return self._c.connected

    def getActualTCPPose(self) -> list[float]:
        return list(self._get("getActualTCPPose", self._c.tcp_pose))

    def getActualQ(self) -> list[float]:
        return list(self._get("getActualQ", lambda: self._c.q.tolist()))

    def getActualQd(self) -> list[float]:
        return list(self._get("getActualQd", lambda: self._c.qd.tolist()))

    def getActualTCPForce(self) -> list[float]:
        return list(self._get("getActualTCPForce", self._c.tcp_force))

    def getTimestamp(self) -> float:
        return float(self._get("getTimestamp", lambda: time.monotonic() - self._c._start))

    def getSafetyMode(self) -> int:
        return int(self._get("getSafetyMode", lambda: self._c.safety_mode))

    def isProtectiveStopped(self) -> bool:
        return bool(self._get("isProtectiveStopped", lambda: self._c.safety_mode == PROTECTIVE_STOP))

    def isEmergencyStopped(self) -> bool:
        return bool(self._get("isEmergencyStopped", lambda: self._c.safety_mode == ROBOT_EMERGENCY_STOP))

    def disconnect(self) -> None:
        self._c.call("disconnect")


class FakeDashboardClient:
    """ur_rtde's DashboardClient: the model and serial number for the session metadata."""

    def __init__(self, controller: FakeController) -> None:
        self._c = controller

    def getRobotModel(self) -> str:
        self._c.call("getRobotModel")
        return self._c.model

    def getSerialNumber(self) -> str:
        self._c.call("getSerialNumber")
        return self._c.serial

    def polyscopeVersion(self) -> str:
        self._c.call("polyscopeVersion")
        return self._c.polyscope

    def disconnect(self) -> None:
        self._c.call("disconnect")
