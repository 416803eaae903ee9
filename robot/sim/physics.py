"""The dynamic world's stepping (`physics = "dynamic"`): MuJoCo at 500 Hz under the 30 Hz loop, the arm on a
speedL-like joint servo, the tool's gripper and the wrist force/torque sensor.

Per control tick the arm follows the commanded end-effector twist as a UR under speedL does: the twist becomes
joint velocity targets once a tick (the damped-least-squares IK of `SimRobot`, limited to the UR5e's joint
speed); each 2 ms physics step the joint velocities move towards them by at most `JOINT_ACCEL` (the whole
vector scaled, so the end-effector keeps its direction), integrate into joint setpoints, and stiff joint
servos (robot/sim/_dynamic.py) track setpoint and velocity against whatever the tool touches. The physics
steps until the sim time reaches the tick's time on the session clock: 500 / 30 is not an integer, so a tick
takes 16 or 17 steps, tick k ending at step ceil(k * 500 / rate), never drifting.

What the sim does not model: motor and gearbox dynamics beyond the servo (no friction, backlash, torque
ripple or joint flexibility; the motors' inertia as each joint's armature), the UR's own protective stops and
force mode, the cable, collisions of the arm's links (only the tool, the table and the objects collide), the
sensor's temperature, hysteresis and cross-talk (its errors are bias, linear drift and white noise), and
deformable or articulated objects (each is one rigid body).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..arm import JOINT_LIMITS, JOINT_NAMES
from ..task.spec import Task
from ..types import FloatArray, WrenchSample
from ._dynamic import JOINT_TORQUE_NM, SERVO_KP, SERVO_KV, TIMESTEP_S
from ._tool import FINGERS, FT_SITE, TOOL_BODY
from ._wrist import WristSensor

STEP_HZ = 500.0
STEP_NS = 2_000_000
# The joint acceleration limit [rad/s^2]: half the most a UR's speedJ/speedL accepts (ur_rtde's
# UR_JOINT_ACCELERATION_MAX, 40). The arm stops from its top speed within a control tick (a force limit's retreat
# takes hold in the tick after it is asked for); lower (the UR MoveIt configuration's conservative 5-10) stops
# it later, and the force keeps climbing past what one tick's drive adds (robot/sim/poke.py measures that).
JOINT_ACCEL = 20.0
# How fast each finger's setpoint moves to its command [m/s]: a parallel gripper closes at a bounded speed
# (Robotiq's 2F-85: 20-150 mm/s); a setpoint that jumped would drive the fingers through a small object in one
# 2 ms step.
FINGER_SPEED = 0.1
N_ARM = len(JOINT_NAMES)


def steps_at(tick: int, rate_hz: float) -> int:
    """The physics steps done when tick `tick` starts: the first whose time reaches the tick's, ceil(k 500 / rate)."""
    return math.ceil(tick * STEP_HZ / rate_hz - 1e-6)


class Physics:
    """Steps a dynamic world's MuJoCo model for `SimRobot` (see the module's docstring).

    Args:
        mujoco: the mujoco module.
        model: the compiled dynamic world (`world_mjcf(..., dynamic=...)`).
        data: its data.
        task: the task (its tool and wrist sensor).
        start_ns: the session clock's start [ns]: sample stamps are start + step * 2 ms.
        seed: the sensor noise's seed.
    """

    def __init__(self, mujoco: Any, model: Any, data: Any, task: Task, start_ns: int, seed: int = 0) -> None:
        self._mj, self.model, self.data = mujoco, model, data
        self._start_ns = int(start_ns)
        self._kv_over_kp = np.array(SERVO_KV) / np.array(SERVO_KP)
        # The setpoint stays within the error at which each joint's servo saturates at its torque limit: more
        # would be windup (a real UR faults on such a following error).
        self._max_error = np.array(JOINT_TORQUE_NM) / np.array(SERVO_KP)
        self._lo, self._hi = np.array(JOINT_LIMITS, dtype=np.float64).T.copy()
        self._q_ref = np.array(data.qpos[:N_ARM], dtype=np.float64)
        self._v = np.zeros(N_ARM)
        self.steps = 0
        self._acc, self._res = np.zeros(model.nv), np.zeros(model.nv)
        self.sensor: WristSensor | None = None
        self._every = 0
        if task.wrench is not None:
            self.sensor = WristSensor(model, data, task.wrench, start_ns, seed)
            self._every = round(STEP_HZ / task.wrench.rate_hz)
        self._samples: list[WrenchSample] = []
        self.last_sample: WrenchSample | None = None  # the sensor's latest reading (the goal test's wrench)
        self.tool = task.tool
        self._fingers = [int(model.joint(f).qposadr[0]) for f in FINGERS] if self.has_gripper else []
        self._finger_ctrl = [int(model.actuator(f).id) for f in FINGERS] if self.has_gripper else []
        self._tool_bodies = _subtree(model, int(model.body(TOOL_BODY).id))
        self._site = int(model.site(FT_SITE).id)
        self.watch_contacts = False
        self.contact_peak_n = 0.0
        self._finger_target = 0.0  # each finger's commanded position [m] (its setpoint moves there: FINGER_SPEED)
        self.grip(0.0)
        for act in self._finger_ctrl:
            data.ctrl[act] = self._finger_target  # a gripper starts at its command
        data.ctrl[:N_ARM] = self._q_ref

    @property
    def has_gripper(self) -> bool:
        """True where the tool is a gripper."""
        return self.tool is not None and self.tool.has_gripper

    def hold(self) -> None:
        """Holds the arm where it is now, at rest (after a teleport: `SimRobot.set_joints`)."""
        self.data.qvel[:N_ARM] = 0.0
        self._q_ref = np.array(self.data.qpos[:N_ARM], dtype=np.float64)
        self._v = np.zeros(N_ARM)
        self.data.ctrl[:N_ARM] = self._q_ref

    def run(self, qdot: FloatArray, until_step: int) -> None:
        """Steps to `until_step` driving the joints towards velocities `qdot` [rad/s] (see the module)."""
        mj, model, data = self._mj, self.model, self.data
        lim = JOINT_ACCEL * TIMESTEP_S
        for n in range(self.steps, until_step):
            dv = qdot - self._v
            peak = float(np.max(np.abs(dv)))
            if peak > lim:
                dv *= lim / peak
            self._v += dv
            q = data.qpos[:N_ARM]
            ref = np.minimum(np.maximum(self._q_ref + self._v * TIMESTEP_S, self._lo), self._hi)
            self._q_ref = np.minimum(np.maximum(ref, q - self._max_error), q + self._max_error)
            data.ctrl[:N_ARM] = self._q_ref + self._kv_over_kp * self._v
            self._feed_forward(dv / TIMESTEP_S)
            if self._finger_ctrl:
                self._move_fingers()
            mj.mj_step(model, data)  # its sensors and contacts are the state of step n, before integrating
            if self._every and n % self._every == 0:
                assert self.sensor is not None
                self.last_sample = self.sensor.sample(self._start_ns + n * STEP_NS)
                self._samples.append(self.last_sample)
            if self.watch_contacts:
                force = float(np.linalg.norm(self.contact_wrench()[:3]))
                self.contact_peak_n = max(self.contact_peak_n, force)
        self.steps = max(self.steps, until_step)

    def _feed_forward(self, accel: FloatArray) -> None:
        """The servo's torque feed-forward: the arm's inertia times the setpoint's acceleration [rad/s^2] plus
        its Coriolis and centrifugal torques (gravity is compensated apart), so the arm follows its setpoint in
        free space while the servo's stiffness stays that of a compliant contact."""
        self._acc[:N_ARM] = accel
        self._mj.mj_mulM(self.model, self.data, self._res, self._acc)
        d = self.data
        d.qfrc_applied[:N_ARM] = self._res[:N_ARM] + d.qfrc_bias[:N_ARM] - d.qfrc_gravcomp[:N_ARM]

    def take_samples(self) -> tuple[WrenchSample, ...]:
        """The wrench samples since the last call, oldest first."""
        out, self._samples = tuple(self._samples), []
        return out

    def grip(self, command: float) -> None:
        """Sets the gripper's command: 0 open (the fingers `stroke` apart) to 1 closed (nothing between them)."""
        if not self.has_gripper:
            return
        assert self.tool is not None
        c = min(1.0, max(0.0, float(command))) if math.isfinite(command) else 0.0
        self._finger_target = (1.0 - c) * self.tool.stroke / 2

    def _move_fingers(self) -> None:
        """One physics step of the fingers' setpoints towards their command, at most FINGER_SPEED."""
        step = FINGER_SPEED * TIMESTEP_S
        for act in self._finger_ctrl:
            now = float(self.data.ctrl[act])
            self.data.ctrl[act] = now + min(step, max(-step, self._finger_target - now))

    def opening(self) -> float | None:
        """The measured opening between the fingers [m] (None without a gripper)."""
        if not self.has_gripper:
            return None
        return float(sum(self.data.qpos[a] for a in self._fingers))

    def contact_wrench(self) -> FloatArray:
        """The wrench of every contact on the tool (the world's on it), noise-free, from MuJoCo's contacts at the
        data's last computed state: (fx, fy, fz, tx, ty, tz) [N, N m] in tool0, torque about its origin."""
        return tool_contact_wrench(self._mj, self.model, self.data, self._tool_bodies, self._site)


def _subtree(model: Any, root: int) -> frozenset[int]:
    """The body ids of `root` and its descendants."""
    out = {root}
    for b in range(root + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.add(b)
    return frozenset(out)


def tool_contact_wrench(mujoco: Any, model: Any, data: Any, bodies: frozenset[int], site: int) -> FloatArray:
    """The sum of MuJoCo's contact forces on the bodies `bodies` (`mj_contactForce`), in the frame of `site`,
    torque about its origin: (fx, fy, fz, tx, ty, tz) [N, N m]. Contacts between two of `bodies` cancel and are
    left out."""
    force, torque = np.zeros(3), np.zeros(3)
    origin = data.site_xpos[site]
    local = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])
        on1, on2 = b1 in bodies, b2 in bodies
        if on1 == on2:
            continue
        mujoco.mj_contactForce(model, data, i, local)
        frame = c.frame.reshape(3, 3)  # rows: the contact's normal (geom1 to geom2) and tangents
        f = frame.T @ local[:3]  # the force geom1 exerts on geom2, world frame
        t = frame.T @ local[3:]
        sign = 1.0 if on2 else -1.0
        force += sign * f
        torque += sign * (t + np.cross(c.pos - origin, f))
    rot = data.site_xmat[site].reshape(3, 3)
    return np.concatenate([rot.T @ force, rot.T @ torque])
