"""The scripted teacher: stands in for the human with a joystick and a record button.

It sees the privileged cup position, as a human sees the cup. A session alternates two phases:

- *reposition* (record button off, 5-20 s of session clock): the teacher may move the cup, then brings the
  arm to a new, varied start pose and waits out the rest of the phase. In the paper this time was not
  recorded but counted in the demo minutes; here it is captured with the button off.
- *demo* (record button on): the teacher servos the camera above the cup through a joystick model
  (reaction delay, stick lag, noise, deadzone, saturation at max speed, and so some overshoot) and releases
  the button once the goal test has held for `goal_hold_s`.

Everything random comes from one seeded generator: the same seed gives the same session.
"""

from __future__ import annotations

import math
from collections import deque
from enum import Enum
from typing import Any, NamedTuple

import numpy as np

from ._geometry import axis_angle, rotation_between, rotvec_to_matrix
from .command import Command
from .config import TeacherConfig
from .goal import GoalSpec, at_goal
from .safety import Workspace, load_workspace
from .sim import SimRobot
from .types import FloatArray, Observation, Twist


class Phase(Enum):
    """What the teacher is doing."""

    REPOSITION = "reposition"
    DEMO = "demo"


class TeacherAction(NamedTuple):
    """The teacher's output at one tick.

    Attributes:
        twist: the joystick twist (end-effector frame): what is recorded as the teleop command, the label.
        recording: the record button.
        disturbance: the DART push to add to the applied command (zero unless `perturb` > 0).
    """

    twist: Twist
    recording: bool
    disturbance: Twist = Twist()


class ScriptedTeacher:
    """A seeded joystick teacher for the sim cup task (see the module docstring)."""

    def __init__(
        self,
        sim: SimRobot,
        workspace: Workspace,
        goal: GoalSpec | None = None,
        config: TeacherConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.sim = sim
        self.workspace = workspace
        self.goal = goal or GoalSpec()
        self.config = config or TeacherConfig()
        self._rng = np.random.default_rng(seed)
        self._dt = 1.0 / sim.rate_hz
        delay_ticks = round(self.config.reaction_delay_s * sim.rate_hz)
        self._seen: deque[FloatArray] = deque(maxlen=delay_ticks + 1)
        self._stick = np.zeros(6)
        self._push = np.zeros(6)
        self._home_rot = sim.ee_rotation()
        self.phase = Phase.REPOSITION
        self.demos_started = 0
        self.demos_succeeded = 0
        self._phase_ticks = 0
        self._hold_ticks = 0
        self._begin_reposition(first=True)

    # -- the per-tick decision ------------------------------------------------------------------------

    def act(self, obs: Observation) -> TeacherAction:
        """The joystick twist and button state for this tick, given what the robot reports."""
        self._phase_ticks += 1
        if self.phase is Phase.REPOSITION:
            if self._phase_ticks * self._dt >= self._reposition_len:
                self._begin_demo()
                return TeacherAction(self._joystick(), True, self._disturbance())
            return TeacherAction(self._reposition_twist(), False)
        if at_goal(obs.ee_pose, self.sim.cup_position(), self.goal):
            self._hold_ticks += 1
        else:
            self._hold_ticks = 0
        if self._hold_ticks * self._dt >= self.config.goal_hold_s:
            self.demos_succeeded += 1
            self._begin_reposition()
            return TeacherAction(Twist(), False)
        if self._phase_ticks * self._dt >= self.config.demo_timeout_s:
            self._begin_reposition()
            return TeacherAction(Twist(), False)
        return TeacherAction(self._joystick(), True, self._disturbance())

    def servo(self, fresh: bool = False) -> Twist:
        """The demonstration stick towards the goal for this tick, without the phase machine: what the
        teacher does when it takes over from a policy. `fresh` forgets the stick's lag and reaction history
        (a new correction starts from a centred stick)."""
        if fresh:
            self._seen.clear()
            self._stick = np.zeros(6)
        return self._joystick()

    # -- phases ---------------------------------------------------------------------------------------

    def _begin_demo(self) -> None:
        self.phase = Phase.DEMO
        self.demos_started += 1
        self._phase_ticks = 0
        self._hold_ticks = 0
        self._seen.clear()
        self._stick = np.zeros(6)
        self._push = np.zeros(6)

    def _begin_reposition(self, first: bool = False) -> None:
        cfg = self.config
        self.phase = Phase.REPOSITION
        self._phase_ticks = 0
        lo, hi = cfg.reposition_s
        self._reposition_len = float(self._rng.uniform(lo, hi))
        if not first and self._rng.random() < cfg.move_cup_probability:
            # The human picks the cup up and puts it down elsewhere.
            self.sim.set_cup((self._rng.uniform(*cfg.cup_x), self._rng.uniform(*cfg.cup_y)))
        self._start_pos, self._start_rot = self._sample_start()

    def _sample_start(self) -> tuple[FloatArray, FloatArray]:
        """A varied start pose near the cup, cup in view, inside the workspace: position [m], rotation.

        The camera is tilted towards the cup by up to `start_tilt_deg`, then jittered, so the cup is in the
        image when the demo starts (a human starts where they can see what to servo to).
        """
        cfg = self.config
        cup_top = self.goal.target(self.sim.cup_position()) - np.array([0.0, 0.0, self.goal.height_m])
        # The cup stays within this angle [rad] of the camera axis (the half field of view is 30 degrees).
        in_view = math.radians(cfg.start_tilt_deg + 15.0)
        for _ in range(200):
            r = self._rng.uniform(*cfg.start_offset_m)
            phi = self._rng.uniform(-math.pi, math.pi)
            h = self._rng.uniform(*cfg.start_height_m)
            pos = cup_top + np.array([r * math.cos(phi), r * math.sin(phi), h])
            if self.workspace.distance(pos) < -0.02 and math.atan2(r, h) <= in_view:
                break
        to_cup = (cup_top - pos) / np.linalg.norm(cup_top - pos)
        towards = rotation_between(np.array([0.0, 0.0, -1.0]), to_cup)
        angle = float(np.linalg.norm(towards))
        tilt_max = math.radians(cfg.start_tilt_deg)
        if angle > tilt_max:
            towards *= tilt_max / angle
        jitter = self._rng.normal(0.0, math.radians(5.0), 3) * np.array([1.0, 1.0, 0.0])
        tilt = towards + jitter
        if np.linalg.norm(tilt) > tilt_max:
            tilt *= tilt_max / np.linalg.norm(tilt)
        yaw = math.radians(self._rng.uniform(-cfg.start_yaw_deg, cfg.start_yaw_deg))
        self.start_tilt_yaw = (tilt[:2].copy(), yaw)  # [rad]: rot = R(tilt) R(yaw about z) R(home)
        rot = rotvec_to_matrix(tilt) @ rotvec_to_matrix(np.array([0.0, 0.0, yaw])) @ self._home_rot
        return pos, rot

    # -- the two controllers --------------------------------------------------------------------------

    def _pose_error_ee(self, target_pos: FloatArray, target_rot: FloatArray | None) -> FloatArray:
        """Position and orientation error to a target, in the current end-effector frame."""
        rot = self.sim.ee_rotation()
        lin = rot.T @ (target_pos - self.sim.ee_position())
        if target_rot is None:
            # Only the tilt matters for the goal: turn the camera axis onto straight down, keep the yaw.
            axis = rot[:, 2]
            down = np.array([0.0, 0.0, -1.0])
            cross = np.cross(axis, down)
            sin = float(np.linalg.norm(cross))
            angle = math.atan2(sin, float(np.dot(axis, down)))
            ang_world = cross / sin * angle if sin > 1e-9 else np.zeros(3)
        else:
            ang_world = axis_angle(target_rot @ rot.T)
        return np.concatenate([lin, rot.T @ ang_world])

    def _reposition_twist(self) -> Twist:
        """A brisk, clean move to the sampled start pose (the human positioning the arm)."""
        err = self._pose_error_ee(self._start_pos, self._start_rot)
        lin, ang = 2.0 * err[:3], 2.0 * err[3:]
        lin *= min(1.0, 0.2 / max(float(np.linalg.norm(lin)), 1e-12))
        ang *= min(1.0, 0.8 / max(float(np.linalg.norm(ang)), 1e-12))
        return Twist.from_array(np.concatenate([lin, ang]))

    def _disturbance(self) -> Twist:
        """The DART push for this tick: an Ornstein-Uhlenbeck process with std `perturb` of full stick."""
        cfg = self.config
        if cfg.perturb == 0:
            return Twist()
        a = self._dt / cfg.perturb_tau_s
        self._push += -a * self._push + cfg.perturb * math.sqrt(2.0 * a) * self._rng.normal(0.0, 1.0, 6)
        scale = np.array([cfg.max_linear] * 3 + [cfg.max_angular] * 3)
        return Twist.from_array(np.clip(self._push, -1.0, 1.0) * scale)

    def _joystick(self) -> Twist:
        """The demo command: a delayed, lagging, noisy, dead-zoned, saturating 6-axis stick."""
        cfg = self.config
        self._seen.append(self._pose_error_ee(self.goal.target(self.sim.cup_position()), None))
        err = self._seen[0]  # what the teacher reacts to: the view `reaction_delay_s` ago
        scale = np.array([cfg.max_linear] * 3 + [cfg.max_angular] * 3)
        gains = np.array([cfg.gain_linear] * 3 + [cfg.gain_angular] * 3)
        wanted = np.clip(gains * err / scale, -1.0, 1.0)
        alpha = 1.0 if cfg.stick_lag_s == 0 else min(1.0, self._dt / cfg.stick_lag_s)
        self._stick += alpha * (wanted - self._stick)
        stick = np.clip(self._stick + self._rng.normal(0.0, cfg.noise, 6), -1.0, 1.0)
        live = np.abs(stick) > cfg.deadzone
        # A joystick's deadzone rescales the live range so output is continuous at its edge.
        out = np.where(live, (stick - np.sign(stick) * cfg.deadzone) / (1.0 - cfg.deadzone), 0.0)
        return Twist.from_array(out * scale)


def sample_demo_starts(n: int, seed: int, config: TeacherConfig | None = None) -> list[dict[str, Any]]:
    """`n` start poses drawn as the teacher draws its demonstrations' starts (cup position, offset, tilt,
    yaw), as deploy pose dicts with the cup's position: the training start distribution, for DAgger rounds
    (never the evaluation poses)."""
    out = []
    with SimRobot() as sim:
        teacher = ScriptedTeacher(sim, load_workspace(), GoalSpec(), config or TeacherConfig(), seed=seed)
        cfg = teacher.config
        for i in range(n):
            cup = (float(teacher._rng.uniform(*cfg.cup_x)), float(teacher._rng.uniform(*cfg.cup_y)))
            sim.set_cup(cup)
            pos, _ = teacher._sample_start()
            tilt, yaw = teacher.start_tilt_yaw
            offset = pos - teacher.goal.target(sim.cup_position())
            out.append(
                {
                    "name": f"train-{i + 1}",
                    "offset": [float(v) for v in offset],
                    "tilt": [math.degrees(float(tilt[0])), math.degrees(float(tilt[1]))],
                    "yaw": math.degrees(yaw),
                    "cup_xy": list(cup),
                }
            )
    return out


class TeacherSource:
    """The scripted teacher as a command source of the control loop (`demotape record`)."""

    def __init__(self, teacher: ScriptedTeacher) -> None:
        self.teacher = teacher

    def act(self, obs: Observation) -> Command:
        """The teacher's stick and button (and its DART push, applied but not recorded as the command)."""
        a = self.teacher.act(obs)
        return Command(a.twist, a.recording, disturbance=a.disturbance)
