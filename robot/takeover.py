"""Takeover during deployment (HG-DAgger): an operator watches the policy drive and takes over when it goes
wrong; their corrections are recorded as demonstrations (the record button is on while they drive).

`TakeoverSource` runs the policy every tick (so its output is recorded beside the operator's) and hands the
arm to the operator while the operator says so: a person holding the takeover button (`DeviceSource`), or
`TeacherTakeover`, the scripted teacher playing the person in the sim by a fixed rule.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .command import Command, CommandSource, Event
from .config import as_stored
from .safety import Workspace
from .sim.robot import SimRobot
from .task.goal import GoalSpec, at_goal
from .teacher import ScriptedTeacher, TeacherConfig
from .types import Observation


@dataclass(frozen=True)
class TakeoverRule:
    """When the scripted teacher takes over from a policy, and when it hands back.

    It takes over once any of these has held for `patience_s`:
    - the target leaves the centre of the image: its top is more than `max_target_angle_deg` off the optical
      axis (the half field of view is 30 deg);
    - the camera tilts past the demonstrations' range: more than `max_tilt_deg` from straight down (demos
      start within 30 deg and only straighten up);
    - no progress: the flange got less than `min_progress_m` closer to the goal over `progress_window_s`,
      while not at the goal.
    It corrects towards the goal with its demonstration stick and hands back once the goal test holds.

    Attributes:
        max_target_angle_deg: [deg].
        max_tilt_deg: [deg].
        min_progress_m: [m].
        progress_window_s: [s].
        patience_s: how long a condition must hold [s].
    """

    max_target_angle_deg: float = 20.0
    max_tilt_deg: float = 30.0
    min_progress_m: float = 0.01
    progress_window_s: float = 3.0
    patience_s: float = 0.5

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for metadata, under the file format's names (`robot.config.as_stored`)."""
        return as_stored(asdict(self))


class TeacherTakeover:
    """The scripted teacher as the operator of a deploy trial (sim only: it sees the target's true pose)."""

    def __init__(
        self,
        sim: SimRobot,
        workspace: Workspace,
        goal: GoalSpec | None = None,
        rule: TakeoverRule | None = None,
        config: TeacherConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.sim = sim
        self.goal = goal or GoalSpec()
        self.rule = rule or TakeoverRule()
        self.teacher = ScriptedTeacher(
            sim, workspace, self.goal, config or TeacherConfig(perturb=0.0), seed=seed, vary_scene=False
        )
        self.active = False
        self.reason = ""
        self._bad = 0
        window = max(1, round(self.rule.progress_window_s * sim.rate_hz))
        self._distance: deque[float] = deque(maxlen=window + 1)
        self._patience = max(1, round(self.rule.patience_s * sim.rate_hz))

    def _why(self, obs: Observation) -> str:
        r = self.rule
        rot = self.sim.ee_rotation()
        axis = rot[:, 2]
        frame = self.teacher.frame()
        tilt = math.degrees(math.acos(float(np.clip(axis @ frame.view, -1.0, 1.0))))
        if tilt > r.max_tilt_deg:
            return f"tilt {tilt:.0f} deg > {r.max_tilt_deg:.0f}"
        to_target = frame.point - self.sim.ee_position()
        angle = math.degrees(
            math.acos(float(np.clip(axis @ to_target / max(float(np.linalg.norm(to_target)), 1e-9), -1, 1)))
        )
        if angle > r.max_target_angle_deg:
            return f"cup {angle:.0f} deg off the image centre"
        d = self._distance
        if len(d) == d.maxlen and d[0] - d[-1] < r.min_progress_m:
            return f"no progress: {100 * (d[0] - d[-1]):.1f} cm closer in {r.progress_window_s:.0f} s"
        return ""

    def act(self, obs: Observation) -> Command:
        """The teacher's stick while it has taken over; otherwise a zero command that leaves the policy be."""
        goal_now = at_goal(obs.ee_pose, self.sim.target_position(), self.goal, self.sim.target_yaw())
        self._distance.append(float(np.linalg.norm(self.teacher.aim() - self.sim.ee_position())))
        if self.active:
            if goal_now:
                self.active = False
                self._bad = 0
                self._distance.clear()
                return Command()
            return Command(self.teacher.servo(), True, takeover=True)
        why = "" if goal_now else self._why(obs)
        self._bad = self._bad + 1 if why else 0
        if self._bad >= self._patience:
            self.active, self.reason = True, why
            return Command(self.teacher.servo(fresh=True), True, takeover=True)
        return Command()


class TakeoverSource:
    """A policy with an operator ready to take over (`deploy --takeover`).

    Args:
        policy: the policy's source (its commands carry `policy`).
        operator: a source whose commands say `takeover` while it drives (a `DeviceSource` with its takeover
            button held, or a `TeacherTakeover`).
    """

    def __init__(self, policy: CommandSource, operator: CommandSource) -> None:
        self.policy = policy
        self.operator = operator
        self.takeovers = 0
        self._active = False
        self._events: list[Event] = []

    def poll_events(self) -> list[Event]:
        """Takeover start / end, and the operator's own events."""
        out, self._events = self._events, []
        poll = getattr(self.operator, "poll_events", None)
        return out + (poll() if poll is not None else [])

    def act(self, obs: Observation) -> Command:
        p = self.policy.act(obs)
        o = self.operator.act(obs)
        if o.takeover != self._active:
            self._active = o.takeover
            self.takeovers += o.takeover
            reason = getattr(self.operator, "reason", "") if o.takeover else ""
            self._events.append(
                Event("takeover_start", reason or "operator took over")
                if o.takeover
                else Event("takeover_end", "handed back to the policy")
            )
        if o.takeover:
            return Command(o.teleop, True, policy=p.policy, takeover=True, gripper=o.gripper)
        return Command(policy=p.policy, gripper=p.gripper)  # a policy's gripper command, where it gives one
