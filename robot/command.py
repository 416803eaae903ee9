"""What drives the arm each tick: a command source (the scripted teacher, a person's device, a policy, or a
policy with a person ready to take over) and the command it gives.

The control loop (`demotape.recorder.loop`) is the same for every source: observe -> source -> t_final =
t_command + t_safety -> robot -> recorder. A source only says what it wants; the loop adds the safety twist,
applies it and records everything.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

from .types import Observation, Twist


class Command(NamedTuple):
    """One tick's command from a source.

    Attributes:
        teleop: the operator's twist (teacher or person; recorded on /teleop/twist) [m/s, rad/s], ee frame.
        recording: the record button (a demonstration, or a correction during takeover, is in progress).
        policy: the network's output, recorded on /policy/twist; None when no policy runs.
        takeover: the operator's twist replaces the policy's this tick (HG-DAgger intervention).
        disturbance: an unrecorded push added to the applied twist (DART noise during scripted demos).
        discard: the operator asked to discard the latest demonstration this tick (the discard button); the
            recorder marks it dropped in the session's edits (it stays in the file).
        gripper: the gripper command in [0, 1] (0 open, 1 closed: the action's 7th component, recorded on
            /gripper/command); None on an arm without a gripper, or a source that leaves it as it is.
    """

    teleop: Twist = Twist()
    recording: bool = False
    policy: Twist | None = None
    takeover: bool = False
    disturbance: Twist = Twist()
    discard: bool = False
    gripper: float | None = None

    def drive(self) -> Twist:
        """The twist the source asks the arm to move by, before the safety term: the policy's unless the
        operator has taken over (or no policy runs), plus the disturbance."""
        base = self.teleop if self.policy is None or self.takeover else self.policy
        return base + self.disturbance


@runtime_checkable
class CommandSource(Protocol):
    """Anything that turns an observation into a command, once per tick."""

    def act(self, obs: Observation) -> Command:
        """The command for this tick."""
        ...


class Event(NamedTuple):
    """Something that happened during a session, recorded on /events (docs/format.md).

    Attributes:
        kind: a short machine-readable name ("device_lost", "takeover_start", "protective_stop", ...).
        message: one line for a person.
    """

    kind: str
    message: str = ""
