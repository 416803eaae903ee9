"""The robot protocol: what recorder/, dataset/ and player/ may assume of any robot, sim or real."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from .types import Observation, Twist


@runtime_checkable
class Robot(Protocol):
    """An eye-in-hand arm under end-effector twist control, ticking at `rate_hz` on the session clock.

    A real backend blocks in `observe` until the next camera frame; the sim renders its current state.
    `command` applies a twist for one control period (the sim advances its clock by one period).

    Optional, asked for with getattr by the loop and the session metadata: `poll_events() -> list[Event]`
    (faults since the last call, recorded on /events) and `metadata() -> dict` (backend name, controller
    model and serial, camera settings; see `ur.UrRobot`).

    Sensors beyond the wrist camera, also optional attributes (docs/format.md): `cameras` (a tuple of
    `task.rig.CameraSpec`: the other cameras, whose newest frames `Observation.cameras` holds), `has_wrench`
    (True: `Observation.wrench` holds the wrist force/torque samples) and `has_gripper` (True: the arm has a
    gripper, `Observation.gripper` its opening, and `grip(command)` sets its command in [0, 1], 0 open).
    """

    @property
    def rate_hz(self) -> float:
        """Control and camera rate [Hz]."""
        ...

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in the order JointState uses."""
        ...

    def now_ns(self) -> int:
        """The current session-clock time [ns]."""
        ...

    def observe(self) -> Observation:
        """The camera frame, end-effector pose and joint state at the current tick."""
        ...

    def command(self, twist: Twist) -> Twist:
        """Applies an end-effector-frame twist for one control period.

        Returns:
            The twist actually applied after the backend's own clamps (speed limits, non-finite input).
        """
        ...

    def close(self) -> None:
        """Releases the backend (renderer, connection)."""
        ...
