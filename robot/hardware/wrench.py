"""The UR's TCP wrench over RTDE as the wrist force/torque sensor (`[wrench]` of the robot TOML).

What the controller gives. ur_rtde's `getActualTCPForce()` is RTDE's `actual_TCP_force`: the external wrench on
the tool (the force the world exerts on it, the payload's weight taken off by the controller's payload
setting), force [N] and torque [N m] *expressed in the base frame*, the torque about the TCP (UR's RTDE guide:
"generalized forces in the TCP"). `reference = "flange"` is for a controller that reports the torque about the
flange instead (UR's own ROS driver treats e-Series readings so): the torque is then moved to the TCP.

What demotape records (docs/format.md, "/wrench"). The wrench in `tool0`, which on this backend is the TCP
(the camera's optical frame, ur.py): f_tool = Rᵀ f, τ_tool = Rᵀ τ_TCP, R the TCP's orientation (base <- TCP)
read with the same sample. Zeroed at session start: the mean of the readings of the first `zero_s` seconds,
in the tool frame, is subtracted from every sample (not the controller's zeroFtSensor: that changes the
controller's state for every program on it, CB3 controllers lack it, and the zero demotape subtracts is stored
in the metadata, so the raw reading can be had back). Start a session with the tool free of contact.

Sampling. A thread polls the receive interface at `rate_hz` on a fixed schedule and keeps a reading each time
the controller's timestamp (`getTimestamp`, the controller's clock [s]) has moved on. Each sample is stamped
with that controller time, mapped onto the session clock (the wall clock) by the smallest wall-minus-controller
difference seen (the reading that arrived fastest), which may creep up by `_CLOCK_SLEW` to follow the clocks'
drift. A host too busy to poll in time loses samples (RTDE keeps only the newest): `demotape info` shows the
rate reached.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import RobotError
from ..geometry import rotvec_to_matrix
from ..task.rig import WRENCH_RATES_HZ, WrenchSpec
from ..types import FloatArray, Wrench, WrenchSample

WRENCH_REFERENCES = ("tcp", "flange")
# The session clock's offset from the controller's may grow by this much per second of controller time
# (100 ppm: beyond any two quartz clocks' drift), so a slow drift is followed, never a network delay.
_CLOCK_SLEW = 1e-4
_BUFFER_S = 2.0  # samples kept when nobody drains them (between connect and the session's first tick)
_FIRST_READING_S = 1.0  # the controller's clock must move within this long [s]


@dataclass(frozen=True)
class WrenchConfig:
    """The `[wrench]` table of the robot TOML: the UR's TCP wrench recorded as `/wrench`.

    Attributes:
        enabled: record the wrench (an e-Series arm: its flange force/torque sensor).
        rate_hz: samples per second: 125, 250 or 500 (the e-Series controller's 500 Hz, every 4th, 2nd or
            reading).
        reference: the point the controller's torque is about: "tcp" (UR's RTDE guide) or "flange".
        zero_s: the first this many seconds of readings are averaged into the zero subtracted from every
            sample [s].
    """

    enabled: bool = False
    rate_hz: float = 125.0
    reference: str = "tcp"
    zero_s: float = 0.2

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise RobotError(f"wrench.enabled must be true or false, got {self.enabled!r}")
        if self.rate_hz not in WRENCH_RATES_HZ:
            raise RobotError(f"wrench.rate_hz must be one of {[int(r) for r in WRENCH_RATES_HZ]}, got {self.rate_hz!r}")
        if self.reference not in WRENCH_REFERENCES:
            raise RobotError(f"wrench.reference must be one of {list(WRENCH_REFERENCES)}, got {self.reference!r}")
        if not (isinstance(self.zero_s, int | float) and 0 < self.zero_s <= 2.0):
            raise RobotError(f"wrench.zero_s must be in (0, 2] s, got {self.zero_s!r}")
        object.__setattr__(self, "rate_hz", float(self.rate_hz))  # TOML's 125 is an int
        object.__setattr__(self, "zero_s", float(self.zero_s))


@dataclass(frozen=True)
class UrWrenchSpec(WrenchSpec):
    """The UR's wrench as the session metadata's `wrench` key describes it: rate, range (the e-Series sensor's,
    the contract's defaults), where the torque is taken, and the zero subtracted.

    Attributes:
        reference: the point the controller's torque was about ("tcp" or "flange"); recorded about the TCP.
        zero: the zero subtracted from every sample, tool frame (fx, fy, fz, tx, ty, tz) [N, N m].
        zero_s: how long the zero was averaged over [s].
    """

    reference: str = "tcp"
    zero: tuple[float, ...] = (0.0,) * 6
    zero_s: float = 0.2

    def to_dict(self) -> dict[str, Any]:
        """The metadata's `wrench` values: no simulated noise, bias or drift (a real sensor has its own)."""
        return {
            "rate_hz": self.rate_hz,
            "range_force": self.range_force,
            "range_torque": self.range_torque,
            "source": "ur_rtde getActualTCPForce (RTDE actual_TCP_force)",
            "reference": self.reference,
            "zeroing": f"mean of the first {self.zero_s:g} s of readings, tool frame, subtracted",
            "zero": list(self.zero),
        }


def tool_wrench(base: Any, tcp_pose: Any, tcp_offset: Any, reference: str = "tcp") -> FloatArray:
    """The controller's base-frame wrench in the TCP frame, the torque about the TCP.

    Args:
        base: (fx, fy, fz, tx, ty, tz) in the base frame [N, N m], the torque about `reference`.
        tcp_pose: the TCP in the base frame, a UR pose (x, y, z [m], rotation vector [rad]).
        tcp_offset: the TCP in the flange frame, a UR pose (the robot TOML's tcp.pose).
        reference: "tcp" or "flange": the point `base`'s torque is about.

    Returns:
        float64[6]: force and torque in the TCP frame, the torque about the TCP.
    """
    w = np.asarray(base, dtype=np.float64).reshape(6)
    rot = rotvec_to_matrix(np.asarray(tcp_pose, dtype=np.float64)[3:])  # base <- TCP
    force, torque = rot.T @ w[:3], rot.T @ w[3:]
    if reference == "flange":
        # The moment about the TCP: t_tcp = t_flange + (p_flange - p_tcp) x f, and p_flange - p_tcp in the TCP
        # frame is -R_offᵀ t_off (the flange seen from the TCP).
        offset = np.asarray(tcp_offset, dtype=np.float64)
        flange_in_tcp = -rotvec_to_matrix(offset[3:]).T @ offset[:3]
        torque = torque + np.cross(flange_in_tcp, force)
    return np.concatenate([force, torque])


class WrenchSampler:
    """Polls the UR's TCP wrench on its own thread; `drain` hands over the samples since the last call.

    Args:
        receive: ur_rtde's RTDEReceiveInterface (getTimestamp, getActualTCPForce, getActualTCPPose).
        config: the `[wrench]` table.
        tcp_offset: the robot TOML's tcp.pose (the TCP in the flange frame).
        clock: the session clock [ns].
        where: names the arm in messages ("UR 192.168.1.102").

    Raises:
        RobotError: the controller gives no wrench (a malformed reading, or its clock does not move).
    """

    def __init__(
        self,
        receive: Any,
        config: WrenchConfig,
        tcp_offset: tuple[float, ...],
        clock: Callable[[], int] = time.time_ns,
        where: str = "UR",
    ) -> None:
        self.config, self._receive, self._offset, self._clock, self._where = config, receive, tcp_offset, clock, where
        self._period = 1.0 / config.rate_hz
        self._samples: collections.deque[WrenchSample] = collections.deque(maxlen=round(_BUFFER_S * config.rate_hz))
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._last_ts: float | None = None
        self._clock_offset: float | None = None  # session clock minus controller clock [ns]
        self._last_stamp = -1
        self.error: str | None = None  # why the thread stopped early (a lost link: ur.py latches it too)
        self.zero = self._zero()
        self._thread = threading.Thread(target=self._run, name="demotape-wrench", daemon=True)
        self._thread.start()

    def spec(self) -> UrWrenchSpec:
        """The metadata's description of the samples."""
        c = self.config
        return UrWrenchSpec(rate_hz=c.rate_hz, reference=c.reference, zero=tuple(self.zero.tolist()), zero_s=c.zero_s)

    def drain(self) -> tuple[WrenchSample, ...]:
        """The samples since the last call, oldest first."""
        with self._lock:
            out = tuple(self._samples)
            self._samples.clear()
        return out

    def close(self) -> None:
        """Stops the thread (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)

    # -- internals ------------------------------------------------------------------------------------

    def _zero(self) -> FloatArray:
        """The mean tool-frame reading over the first `zero_s` seconds of controller time."""
        readings: list[FloatArray] = []
        first: float | None = None
        deadline = time.monotonic() + self.config.zero_s + _FIRST_READING_S
        while time.monotonic() < deadline:
            try:
                got = self._poll()
            except RuntimeError as err:  # ur_rtde: the link is gone
                raise RobotError(f"{self._where}: reading the TCP wrench failed: {err}") from None
            if got is not None:
                ts, wrench = got
                first = ts if first is None else first
                readings.append(wrench)
                if ts - first >= self.config.zero_s:
                    return np.mean(readings, axis=0)
            time.sleep(self._period)
        raise RobotError(
            f"{self._where}: the controller's clock (getTimestamp) did not move for {_FIRST_READING_S:g} s while "
            "demotape zeroed the wrench: no wrench to record"
        )

    def _poll(self) -> tuple[float, FloatArray] | None:
        """One reading (controller time [s], tool-frame wrench) when the controller has a new one, else None."""
        rcv = self._receive
        ts = float(rcv.getTimestamp())
        if self._last_ts is not None and ts - self._last_ts < 0.5 * self._period:
            return None
        self._track_clock(ts)  # at once: the time the reading took to come is all the offset should hold
        raw, pose = rcv.getActualTCPForce(), rcv.getActualTCPPose()
        values = np.asarray(raw, dtype=np.float64).ravel()
        if values.shape != (6,) or not np.all(np.isfinite(values)) or len(pose) != 6:
            raise RobotError(f"{self._where} sent a malformed TCP wrench {list(raw)!r}: no wrench to record")
        self._last_ts = ts
        return ts, tool_wrench(values, pose, self._offset, self.config.reference)

    def _track_clock(self, ts: float) -> None:
        seen = self._clock() - ts * 1e9
        offset = self._clock_offset
        if offset is not None:
            offset += _CLOCK_SLEW * self._period * 1e9  # the creep allowed since the last reading
        self._clock_offset = seen if offset is None else min(offset, seen)

    def _run(self) -> None:
        next_due = time.monotonic()
        while not self._stop.is_set():
            next_due += self._period
            self._stop.wait(max(0.0, next_due - time.monotonic()))
            if next_due < time.monotonic() - self._period:  # fell behind (a busy host): do not catch up
                next_due = time.monotonic()
            try:
                got = self._poll()
            except (RuntimeError, RobotError) as err:  # the link is gone, or the reading broke
                self.error = str(err)
                return
            if got is None:
                continue
            ts, wrench = got
            assert self._clock_offset is not None
            stamp = max(round(ts * 1e9 + self._clock_offset), self._last_stamp + 1)
            self._last_stamp = stamp
            sample = WrenchSample(stamp, Wrench(*(float(v) for v in wrench - self.zero)))
            with self._lock:
                self._samples.append(sample)


def check_wrench_controller(receive: Any, polyscope: str | None, where: str) -> None:
    """Refuses a controller that gives no wrench sensor reading, with one line.

    Raises:
        RobotError: the receive interface has no getActualTCPForce (an old ur_rtde), or the controller is a CB3
            (PolyScope 3.x: no flange sensor; its actual_TCP_force is an estimate from the joint currents).
    """
    if not callable(getattr(receive, "getActualTCPForce", None)):
        raise RobotError(
            f"{where}: the RTDE receive interface has no getActualTCPForce (ur_rtde too old?); [wrench] needs it: "
            "upgrade ur_rtde or set wrench.enabled = false"
        )
    major = _polyscope_major(polyscope)
    if major is not None and major < 5:
        raise RobotError(
            f"{where}: the controller runs {polyscope} (a CB3): it has no wrist force/torque sensor (its TCP "
            "force is an estimate from the joint currents); set wrench.enabled = false in the robot TOML"
        )


def _polyscope_major(version: str | None) -> int | None:
    """5 of 'URSoftware 5.15.0.1 (Jun 2023)'; None where unknown."""
    for word in (version or "").split():
        head = word.split(".")[0]
        if head.isdigit() and "." in word:
            return int(head)
    return None
