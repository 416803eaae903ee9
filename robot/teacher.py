"""The scripted teacher: stands in for the human with a joystick and a record button.

It sees the privileged pose of the task's target (the cup task's cup), as a human sees it. A session
alternates two phases:

- *reposition* (record button off, 5-20 s of session clock): the teacher may move the task's movable objects,
  then brings the arm to a new, varied start pose and waits out the rest of the phase. In the paper this time
  was not recorded but counted in the demo minutes; here it is captured with the button off.
- *demo* (record button on): the teacher servos the camera to the task's goal through a joystick model
  (reaction delay, stick lag, noise, deadzone, saturation at max speed, and so some overshoot) and releases
  the button once the goal test has held for `goal_hold_s`. A demo that has not reached it after
  `demo_timeout_s` is given up on: discarded (the discard button), and the arm is put back home before the
  next start, as it is whenever a joint ends a demo at its limit (`teacher_rehome` events).

Everything random comes from one seeded generator: the same seed gives the same session. A task with
`[variation]` also shows a new scene (light, surfaces, target, distractors, camera) at every reposition, drawn
from a second stream of the same seed, so varying the scene leaves every other draw as it was; with the
variation's `redraw_s` it draws a new one every so often within a demo as well.
"""

from __future__ import annotations

import math
from collections import deque
from enum import Enum
from typing import NamedTuple

import numpy as np

from .command import Command, Event
from .config import TeacherConfig
from .geometry import axis_angle, draw_start, rotation_between, rotvec_to_matrix
from .safety import Workspace
from .sim.robot import SimRobot
from .skills.base import SkillContext, SkillStep
from .skills.run import StagedRun
from .task.goal import GoalFrame, GoalSpec, _clean, at_goal, hold_ticks
from .task.load import Task, load_task
from .task.scene import Scene
from .task.scene_draw import draw_scene, object_footprints
from .task.spec import StartPose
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
        discard: the discard button: the teacher gave up on the demo it just ended (it timed out).
        gripper: the gripper command, 0 open .. 1 closed (None: a task without a gripper).
    """

    twist: Twist
    recording: bool
    disturbance: Twist = Twist()
    discard: bool = False
    gripper: float | None = None


def start_base(goal: GoalSpec, frame: GoalFrame, home_rot: FloatArray) -> FloatArray:
    """The rotation start poses are tilted and turned from: the goal's own when yaw matters, else the home
    rotation turned onto the view (the home itself when it already looks along the view, as the cup's does)."""
    full = goal.rotation(frame)
    if full is not None:
        return full
    turn = rotation_between(home_rot[:, 2], frame.view)
    if float(np.linalg.norm(turn)) < math.radians(1.0):
        return home_rot
    return np.asarray(rotvec_to_matrix(turn) @ home_rot)


START_VIEW_DEG = 30.0  # a demo starts with the target at most this far off the camera axis: the half FOV
LIMIT_MARGIN_RAD = 0.05  # a joint this close to its limit sends the arm home between demos
SCENE_STREAM = 0x5CE7E  # the scene draws' generator is seeded (seed, SCENE_STREAM)


class ScriptedTeacher:
    """A seeded joystick teacher for a sim task (see the module docstring).

    `vary_scene` (with a task that has `[variation]`): draw a new scene at every reposition (`scene`), and with
    its `redraw_s` every so often within a demo too; off, the sim keeps the scene it shows (a teacher taking
    over in a deployment never changes the scene).
    """

    def __init__(
        self,
        sim: SimRobot,
        workspace: Workspace,
        goal: GoalSpec | None = None,
        config: TeacherConfig | None = None,
        seed: int = 0,
        vary_scene: bool = True,
    ) -> None:
        self.sim = sim
        self.workspace = workspace
        self.goal = goal or GoalSpec()
        self.config = config or TeacherConfig()
        self._rng = np.random.default_rng(seed)
        variation = sim.task.variation if vary_scene else None
        self._scene_rng = np.random.default_rng([seed, SCENE_STREAM]) if variation is not None else None
        redraw_s = None if variation is None else variation.redraw_s
        self._redraw_ticks = None if redraw_s is None else max(1, round(redraw_s * sim.rate_hz))
        self.scene: Scene | None = sim.scene
        self._dt = 1.0 / sim.rate_hz
        delay_ticks = round(self.config.reaction_delay_s * sim.rate_hz)
        self._seen: deque[FloatArray] = deque(maxlen=delay_ticks + 1)
        self._stick = np.zeros(6)
        self._linear = self.config.max_linear  # the full-stick linear speed the stick's deflection is of [m/s]
        self._push = np.zeros(6)
        self._home_rot = sim.ee_rotation()
        self.phase = Phase.REPOSITION
        self.demos_started = 0
        self.demos_succeeded = 0
        self.rehomes = 0
        self._events: list[Event] = []
        self._phase_ticks = 0
        self._hold_ticks = 0
        self._hold_needed = hold_ticks(self.config.goal_hold_s, sim.rate_hz)  # a demo ends after these at the goal
        self._staged = bool(sim.task.stages)  # a demo taught stage by stage (robot/skills/)
        self._run: StagedRun | None = None
        self._grip: float | None = 0.0 if sim.has_gripper else None
        self._obs: Observation | None = None
        self._ctx = SkillContext(
            sim.task,
            sim.rate_hz,
            self._rng,
            sim.ee_rotation,
            lambda: tuple(s.wrench for s in (self._obs.wrench if self._obs is not None else ())),
        )
        self._begin_reposition(first=True)

    # -- the per-tick decision ------------------------------------------------------------------------

    def act(self, obs: Observation) -> TeacherAction:
        """The joystick twist and button state for this tick, given what the robot reports."""
        self._phase_ticks += 1
        if self._staged:
            return self._act_staged(obs)
        if self.phase is Phase.REPOSITION:
            if self._phase_ticks * self._dt >= self._reposition_len:
                self._begin_demo()
                return TeacherAction(self._joystick(), True, self._disturbance())
            return TeacherAction(self._reposition_twist(), False)
        if self._redraw_ticks is not None and self._phase_ticks % self._redraw_ticks == 0:
            self._new_scene()  # shown from the next tick's frame on
        if at_goal(obs.ee_pose, self.sim.target_position(), self.goal, self.sim.target_yaw()):
            self._hold_ticks += 1
        else:
            self._hold_ticks = 0
        if self._hold_ticks >= self._hold_needed:
            self.demos_succeeded += 1
            self._begin_reposition()
            return TeacherAction(Twist(), False)
        if self._phase_ticks * self._dt >= self.config.demo_timeout_s:
            # As a person would: a demo that never reached the goal is discarded (kept in the file, left out of
            # every shard), and the arm goes back home before the next one (it may have wound itself up).
            self._begin_reposition(gave_up=True)
            return TeacherAction(Twist(), False, discard=True)
        return TeacherAction(self._joystick(), True, self._disturbance())

    def _act_staged(self, obs: Observation) -> TeacherAction:
        """`act` for a staged task: between demos the arm rises before the scene is reset (the block, the cube put
        back at random by the person) and goes to its start; in a demo each stage is taught by its skill
        (robot/skills/) until every stage's goal has held in order (the button released a tick later, so the
        session's stage events see the last stage end), a stage runs out of time, or the task's time limit."""
        self._obs = obs
        if self.phase is Phase.REPOSITION:
            if self._phase_ticks * self._dt >= self._reposition_len and self._start_pos is not None:
                self._begin_demo()
                self._run = StagedRun(self.sim.task, self.sim.rate_hz)
            else:
                return TeacherAction(self._reposition_twist(), False, gripper=self._grip)
        assert self._run is not None
        if self._redraw_ticks is not None and self._phase_ticks % self._redraw_ticks == 0:
            self._new_scene()  # as in an unstaged demo: shown from the next tick's frame on
        if self._run.done:  # the last stage ended on the tick before
            self.demos_succeeded += 1
            self._begin_reposition()
            return TeacherAction(Twist(), False, gripper=self._grip)
        step = self._run.step(obs.stamp_ns, self.sim.world_state(), self._ctx)
        if step is None and self._run.done:
            return TeacherAction(Twist(), True, gripper=self._grip)
        limit = self.sim.task.goal.time_limit_s or self.config.demo_timeout_s
        if step is None or self._phase_ticks * self._dt >= limit:
            self._begin_reposition(gave_up=True)
            return TeacherAction(Twist(), False, discard=True, gripper=self._grip)
        if step.gripper is not None and self._grip is not None:
            self._grip = float(step.gripper)
        return TeacherAction(self._steer(step), True, self._disturbance(), gripper=self._grip)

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

    def _begin_reposition(self, first: bool = False, gave_up: bool = False) -> None:
        cfg = self.config
        self.phase = Phase.REPOSITION
        self._phase_ticks = 0
        if not first:
            self._rehome_if_needed(gave_up)
        lo, hi = cfg.reposition_s
        self._reposition_len = float(self._rng.uniform(lo, hi))
        if self._staged:
            # The arm rises above the target first, then the person resets the scene (_reset_staged).
            self._grip = None if self._grip is None else 0.0
            self._lift_to = None if first else float(self.aim()[2])
            self._start_pos = None
            if first:
                self._reset_staged(first=True)
            return
        if not first and self._rng.random() < cfg.move_target_probability:
            # The human picks the objects up and puts them down elsewhere.
            self._move_objects()
        if self._scene_rng is not None:
            self._new_scene()
        self._start_pos, self._start_rot = self._sample_start()

    def _reset_staged(self, first: bool = False) -> None:
        """A staged task's scene put back between demos, with the arm above it: every movable object moved (the
        last demo moved them into their goals), a new scene drawn where the task varies, a start sampled."""
        if not first:
            self._move_objects()
        if self._scene_rng is not None:
            self._new_scene()
        self._start_pos, self._start_rot = self._sample_start()

    def _rehome_if_needed(self, gave_up: bool) -> None:
        """Puts the arm back at the sim's home joints (a person in freedrive) after a demo it gave up on, or when
        a joint is within `LIMIT_MARGIN_RAD` of its limit: damped least squares through a wrist singularity can
        wind the joints up to their limits, where no twist brings the arm back. Draws nothing at random."""
        sim = self.sim
        at_limit = sim.joints_at_limit(LIMIT_MARGIN_RAD)
        if not (gave_up or at_limit):
            return
        why = "the demo never reached the goal" if gave_up else ""
        if at_limit:
            why += (" and " if why else "") + f"{', '.join(at_limit)} at the joint limit"
        sim.set_joints(sim.config.home_joints)
        self.rehomes += 1
        self._events.append(Event("teacher_rehome", f"the scripted teacher put the arm back home: {why}"))

    def poll_events(self) -> list[Event]:
        """The teacher's own events since the last poll (`teacher_rehome`)."""
        out, self._events = self._events, []
        return out

    def _new_scene(self) -> None:
        """A scene drawn from the task's variation around the target where it now stands, shown by the sim."""
        task = self.sim.task
        assert task.variation is not None and self._scene_rng is not None
        positions = {o.name: self.sim.object_pose(o.name)[0] for o in task.objects}
        target = (self.sim.target_position(), self.sim.target_yaw())
        scene = draw_scene(task.variation, self._scene_rng, task, target, object_footprints(task, positions))
        self.sim.apply_scene(scene)
        self.scene = scene

    def _move_objects(self) -> None:
        """The target within the teacher's target_x / target_y (and its movable yaw), then every other movable one."""
        cfg = self.config
        for obj in self.sim.task.objects:
            mov = obj.movable
            is_target = obj.name == self.goal.target
            if mov is None and not is_target:
                continue
            if is_target:
                x, y = self._rng.uniform(*cfg.target_x), self._rng.uniform(*cfg.target_y)
            else:
                assert mov is not None
                here = self.sim.object_pose(obj.name)[0]
                x = self._rng.uniform(*mov.x) if mov.x else float(here[0])
                y = self._rng.uniform(*mov.y) if mov.y else float(here[1])
            yaw = math.radians(self._rng.uniform(*mov.yaw_deg)) if mov is not None and mov.yaw_deg else None
            self.sim.set_object(obj.name, (x, y), yaw)

    def frame(self) -> GoalFrame:
        """The goal's frame for the target where it stands now."""
        return self.goal.frame(self.sim.target_position(), self.sim.target_yaw())

    def aim(self) -> FloatArray:
        """The teacher's flange target [m] for the target where it stands now."""
        return self.goal.aim(self.sim.target_position(), self.sim.target_yaw())

    def _sample_start(self) -> tuple[FloatArray, FloatArray]:
        """A varied start pose near the goal, target in view, inside the workspace: position [m], rotation.

        The position is drawn in the goal's frame (a distance across the view, a distance back along it);
        the camera is tilted towards the goal point by up to `start_tilt_deg`, then jittered, so the target is
        in the image when the demo starts (a human starts where they can see what to servo to).
        """
        cfg = self.config
        frame = self.frame()
        look = self.aim() + self.goal.standoff_m * frame.view  # the goal point, as the teacher aims at it
        # The target stays within this angle [rad] of the camera axis (the half field of view is 30 degrees).
        in_view = math.radians(cfg.start_tilt_deg + 15.0)
        for _ in range(200):
            pos, r, h = draw_start(
                self._rng, look, frame, cfg.start_offset_m, cfg.start_offset_by_area, cfg.start_height_m
            )
            if self.workspace.distance(pos) < -0.02 and math.atan2(r, h) <= in_view:
                break
        to_look = (look - pos) / np.linalg.norm(look - pos)
        towards = rotation_between(frame.view, to_look)
        angle = float(np.linalg.norm(towards))
        tilt_max = math.radians(cfg.start_tilt_deg)
        if angle > tilt_max:
            towards *= tilt_max / angle
        j = self._rng.normal(0.0, math.radians(cfg.start_tilt_jitter_deg), 3)
        jitter = j[0] * frame.u + j[1] * frame.v
        for share in (1.0, 0.5, 0.25, 0.0):  # the jitter shrunk (no new draws) until the target is in view
            tilt = towards + share * jitter
            if np.linalg.norm(tilt) > tilt_max:
                tilt *= tilt_max / np.linalg.norm(tilt)
            axis = rotvec_to_matrix(tilt) @ frame.view
            if math.degrees(math.acos(min(1.0, float(np.dot(axis, to_look))))) <= START_VIEW_DEG:
                break
        yaw = math.radians(self._rng.uniform(-cfg.start_yaw_deg, cfg.start_yaw_deg))
        # [rad]: rot = R(tilt) R(yaw about the optical axis) R(base); the tilt about the goal's x and y.
        self.start_tilt_yaw = (np.array([float(np.dot(tilt, frame.u)), float(np.dot(tilt, frame.v))]), yaw)
        base = start_base(self.goal, frame, self._home_rot)
        rot = rotvec_to_matrix(tilt) @ rotvec_to_matrix(_clean(frame.up * yaw)) @ base
        return pos, rot

    # -- the two controllers --------------------------------------------------------------------------

    def _pose_error_ee(
        self, target_pos: FloatArray, target_rot: FloatArray | None, view: FloatArray | None = None
    ) -> FloatArray:
        """Position and orientation error to a target, in the current end-effector frame; with `target_rot` None
        only the camera axis turned onto `view` (default: the goal's view), the yaw kept."""
        rot = self.sim.ee_rotation()
        lin = rot.T @ (target_pos - self.sim.ee_position())
        if target_rot is None:
            # Only the tilt matters for the goal: turn the camera axis onto the view, keep the yaw.
            axis = rot[:, 2]
            down = self.frame().view if view is None else view
            cross = np.cross(axis, down)
            sin = float(np.linalg.norm(cross))
            angle = math.atan2(sin, float(np.dot(axis, down)))
            ang_world = cross / sin * angle if sin > 1e-9 else np.zeros(3)
        else:
            ang_world = axis_angle(target_rot @ rot.T)
        return np.concatenate([lin, rot.T @ ang_world])

    def _reposition_twist(self) -> Twist:
        """A brisk, clean move to the sampled start pose (the human positioning the arm); in a staged task the arm
        first rises straight up to above the target, where the scene is reset."""
        if self._staged and self._start_pos is None:
            here = self.sim.ee_position()
            assert self._lift_to is not None
            if here[2] >= self._lift_to - 0.01:
                self._reset_staged()
            else:
                up = np.array([here[0], here[1], self._lift_to])
                return self._brisk(self._pose_error_ee(up, self.sim.ee_rotation()))
        assert self._start_pos is not None
        return self._brisk(self._pose_error_ee(self._start_pos, self._start_rot))

    @staticmethod
    def _brisk(err: FloatArray) -> Twist:
        """The repositioning twist for a pose error in the end-effector frame."""
        lin, ang = 2.0 * err[:3], 2.0 * err[3:]
        lin *= min(1.0, 0.2 / max(float(np.linalg.norm(lin)), 1e-12))
        ang *= min(1.0, 0.8 / max(float(np.linalg.norm(ang)), 1e-12))
        return Twist.from_array(np.concatenate([lin, ang]))

    def _disturbance(self) -> Twist:
        """The DART push for this tick: an Ornstein-Uhlenbeck process with std `perturb` of full stick, of the
        stick's full speed now: where a skill slows it near a contact (a press at 4 mm/s, not the teacher's
        5 cm/s), the push slows with it, its turn too (30% of the teacher's full stick, linear or angular,
        jabbed or levered a pressed probe past the press goal's range in every demo)."""
        cfg = self.config
        if cfg.perturb == 0:
            return Twist()
        a = self._dt / cfg.perturb_tau_s
        self._push += -a * self._push + cfg.perturb * math.sqrt(2.0 * a) * self._rng.normal(0.0, 1.0, 6)
        slowed = self._linear / cfg.max_linear  # 1 outside a skill's slower stick: the unstaged tasks' push
        scale = np.array([self._linear] * 3 + [cfg.max_angular * slowed] * 3)
        return Twist.from_array(np.clip(self._push, -1.0, 1.0) * scale)

    def _steer(self, step: SkillStep) -> Twist:
        """The joystick steered to a skill's intent (its linear speed capped at `step.speed`)."""
        if step.rotation is None and step.view is None:
            err = self._pose_error_ee(step.position, self.sim.ee_rotation())
        else:
            err = self._pose_error_ee(step.position, step.rotation, step.view)
        return self._joystick(err, step.speed)

    def _joystick(self, error: FloatArray | None = None, speed: float | None = None) -> Twist:
        """The demo command: a delayed, lagging, noisy, dead-zoned, saturating 6-axis stick, steered to the pose
        `error` (end-effector frame; default: the goal's aim), its full-stick linear speed `speed` [m/s] where
        given (default: the teacher's)."""
        cfg = self.config
        if error is None:
            error = self._pose_error_ee(self.aim(), self.goal.rotation(self.frame()))
        self._seen.append(error)
        err = self._seen[0]  # what the teacher reacts to: the view `reaction_delay_s` ago
        linear = cfg.max_linear if speed is None else min(cfg.max_linear, speed)
        if linear != self._linear:
            # A new full-stick speed (a skill slowing near contact, the next stage's at full speed): the hand keeps
            # the arm's speed, not the stick's deflection (a jump of a few mm/s into a contact is a force spike).
            self._stick[:3] *= self._linear / linear
            self._linear = linear
        scale = np.array([linear] * 3 + [cfg.max_angular] * 3)
        gains = np.array([cfg.gain_linear] * 3 + [cfg.gain_angular] * 3)
        wanted = np.clip(gains * err / scale, -1.0, 1.0)
        alpha = 1.0 if cfg.stick_lag_s == 0 else min(1.0, self._dt / cfg.stick_lag_s)
        self._stick += alpha * (wanted - self._stick)
        stick = np.clip(self._stick + self._rng.normal(0.0, cfg.noise, 6), -1.0, 1.0)
        live = np.abs(stick) > cfg.deadzone
        # A joystick's deadzone rescales the live range so output is continuous at its edge.
        out = np.where(live, (stick - np.sign(stick) * cfg.deadzone) / (1.0 - cfg.deadzone), 0.0)
        return Twist.from_array(out * scale)


def sample_demo_starts(
    n: int, seed: int, config: TeacherConfig | None = None, task: Task | None = None
) -> list[StartPose]:
    """`n` start poses drawn as the teacher draws its demonstrations' starts (target position, offset, tilt,
    yaw), as deploy start poses with the target's position: the training start distribution, for DAgger rounds
    (never the evaluation poses). The offset is in the goal's frame, as deploy reads it."""
    task = task or load_task()
    out = []
    with SimRobot(task=task) as sim:
        teacher = ScriptedTeacher(
            sim, task.workspace(), task.goal, config or task.teacher_config(), seed=seed, vary_scene=False
        )
        cfg = teacher.config
        for i in range(n):
            target = (float(teacher._rng.uniform(*cfg.target_x)), float(teacher._rng.uniform(*cfg.target_y)))
            sim.place_target(target)
            pos, _ = teacher._sample_start()
            tilt, yaw = teacher.start_tilt_yaw
            frame = teacher.frame()
            d = pos - teacher.aim()
            out.append(
                StartPose(
                    name=f"train-{i + 1}",
                    offset=(float(np.dot(d, frame.u)), float(np.dot(d, frame.v)), float(np.dot(d, frame.up))),
                    tilt=(math.degrees(float(tilt[0])), math.degrees(float(tilt[1]))),
                    yaw=math.degrees(yaw),
                    target_xy=target,
                )
            )
    return out


class TeacherSource:
    """The scripted teacher as a command source of the control loop (`demotape record`)."""

    def __init__(self, teacher: ScriptedTeacher) -> None:
        self.teacher = teacher

    def act(self, obs: Observation) -> Command:
        """The teacher's stick and button (and its DART push, applied but not recorded as the command)."""
        a = self.teacher.act(obs)
        return Command(a.twist, a.recording, discard=a.discard, disturbance=a.disturbance, gripper=a.gripper)

    def poll_events(self) -> list[Event]:
        """The teacher's events (the loop records them on /events)."""
        return self.teacher.poll_events()
