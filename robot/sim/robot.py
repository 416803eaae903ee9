"""The MuJoCo world standing in for the real arm and the task's objects: twist control and eye-in-hand rendering."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, replace
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..arm import HOME_JOINTS, JOINT_LIMITS, JOINT_NAMES
from ..config import as_stored, check_camera_size
from ..errors import RobotError
from ..geometry import quat_xyzw_from_matrix
from ..task.load import Task, load_task
from ..task.scene import Scene
from ..types import FloatArray, JointState, Observation, Pose, Twist, clamp_twist
from ._mjcf import DynamicWorld, world_mjcf, yaw_quat

if TYPE_CHECKING:
    from ..task.rig import CameraSpec, WrenchSpec
    from ..task.world import WorldState
    from ._cameras import SimCameras
    from ._look import SceneLook
    from .physics import Physics


@dataclass(frozen=True)
class SimConfig:
    """Settings of the simulated world.

    Attributes:
        camera_width: image width [px].
        camera_height: image height [px].
        fovy_deg: camera vertical field of view [deg].
        rate_hz: control and camera rate [Hz] (the UR camera setup in the paper runs at 30 Hz).
        max_joint_speed: joint speed limit [rad/s] (UR5e: pi).
        damping: damped-least-squares damping [m or rad] of the differential IK.
        max_linear_speed: end-effector linear speed limit [m/s] applied to every command.
        max_angular_speed: end-effector angular speed limit [rad/s] applied to every command.
        target_xy: initial position of the task's target object on the table [m], base frame (None: where the
            task's scene puts it).
        home_joints: initial joint positions [rad].
    """

    camera_width: int = 224
    camera_height: int = 224
    fovy_deg: float = 60.0
    rate_hz: float = 30.0
    max_joint_speed: float = math.pi
    damping: float = 0.04
    max_linear_speed: float = 0.25
    max_angular_speed: float = 1.0
    target_xy: tuple[float, float] | None = None
    home_joints: tuple[float, ...] = field(default=HOME_JOINTS)

    def __post_init__(self) -> None:
        for name in ("camera_width", "camera_height"):
            check_camera_size(f"SimConfig.{name}", getattr(self, name))
        checks = {
            "fovy_deg": 1.0 <= self.fovy_deg <= 170.0,
            "rate_hz": 1.0 <= self.rate_hz <= 1000.0,
            "max_joint_speed": self.max_joint_speed > 0,
            "damping": self.damping >= 0,
            "max_linear_speed": self.max_linear_speed > 0,
            "max_angular_speed": self.max_angular_speed > 0,
            "home_joints": len(self.home_joints) == len(JOINT_NAMES),
        }
        for name, ok in checks.items():
            if not ok:
                raise RobotError(f"SimConfig.{name} is out of range: {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        """The config as plain JSON-able values, under the file format's names (`robot.config.as_stored`)."""
        return as_stored(asdict(self))

    def resolved(self, task: Task) -> SimConfig:
        """This config with the task's defaults filled in (the target's position, the task's home)."""
        target = self.target_xy if self.target_xy is not None else tuple(task.target.position)
        home = (
            task.home_joints if task.home_joints is not None and self.home_joints == HOME_JOINTS else self.home_joints
        )
        return replace(self, target_xy=(float(target[0]), float(target[1])), home_joints=tuple(home))


# EGL renders offscreen without a display; MuJoCo reads the choice when it is first imported, so it is made
# when this module is imported (a user's own MUJOCO_GL wins).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


def _import_mujoco() -> Any:
    import mujoco

    return mujoco


class SimRobot:
    """The simulated UR5e-like arm with an eye-in-hand camera, implementing `robot.protocol.Robot`.

    A kinematic task's world is kinematic: a commanded twist becomes joint velocities through damped-least-
    squares differential IK, clamped to the joint speed and position limits, integrated over one control
    period. The session clock starts at `start_ns` and advances exactly one period per `command`. The scene is
    the task's (default: the cup task); every scene object is a mocap body the teacher may move. With
    `scene_slots` (or a task with `[variation]`) the scene can change (`apply_scene`: robot/sim/_look.py).

    A dynamic task's world (`physics = "dynamic"`) steps MuJoCo at 500 Hz under the loop, the arm on a
    speedL-like joint servo, the objects on free joints, the task's tool on the flange and its wrist sensor
    sampled every few steps (robot/sim/physics.py, which also lists what the sim does not model); `seed`
    seeds the sensor's noise.
    """

    def __init__(
        self,
        config: SimConfig | None = None,
        start_ns: int = 0,
        task: Task | None = None,
        scene_slots: int | None = None,
        seed: int = 0,
    ) -> None:
        self.task = task or load_task()
        if not self.task.sim:
            raise RobotError(f"task {self.task.name} has no sim scene (sim = false): run it on a real arm")
        if not self.task.dynamic and (self.task.tool is not None or self.task.wrench is not None):
            raise RobotError(f'task {self.task.name}: a [tool] or [wrench] needs physics = "dynamic"')
        self.config = (config or SimConfig()).resolved(self.task)
        mujoco = _import_mujoco()
        self._mj = mujoco
        variation = self.task.variation
        if variation is not None or scene_slots is not None:  # a world scene variation can change
            scene_slots = max(scene_slots or 0, 0 if variation is None else variation.max_distractors)
        self.mjcf = self._world(scene_slots)
        self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data = mujoco.MjData(self.model)
        self._look: SceneLook | None = None
        if scene_slots is not None:
            from ._look import SceneLook

            self._look = SceneLook(self.model, self.data, self.task, scene_slots)
        self._site = self.model.site("flange").id
        self._camera = self.model.camera("eye_in_hand").id
        self._mocap = {o.name: int(self.model.body(o.name).mocapid[0]) for o in self.task.objects}
        self._free = {n: int(self.model.body(n).id) for n, m in self._mocap.items() if m < 0}  # on free joints
        self._yaw = {o.name: math.radians(o.yaw_deg) for o in self.task.objects}
        self._target = self.task.goal.target
        self._limits = np.array(JOINT_LIMITS, dtype=np.float64)
        self._qvel = np.zeros(len(JOINT_NAMES))
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))
        self._renderer: Any = None
        self._cameras: SimCameras | None = None
        if self.task.cameras:
            from ._cameras import SimCameras

            self._cameras = SimCameras(self.model, self.task.cameras, self._renderer_of)
        self._start_ns = int(start_ns)
        self._tick = 0
        self._physics: Physics | None = None
        self.set_joints(self.config.home_joints)
        for obj in self.task.objects:
            self.set_object(obj.name, obj.position, math.radians(obj.yaw_deg))
        assert self.config.target_xy is not None
        self.place_target(self.config.target_xy)
        if self.task.dynamic:
            from .physics import Physics

            self._physics = Physics(mujoco, self.model, self.data, self.task, self._start_ns, seed)

    def _world(self, scene_slots: int | None) -> str:
        """The MJCF of the task's world at this config's camera (a dynamic task's with its tool and sensor)."""
        task = self.task
        dynamic = DynamicWorld(task.tool, task.wrench is not None) if task.dynamic else None
        cfg = self.config
        return world_mjcf(
            cfg.camera_width, cfg.camera_height, cfg.fovy_deg, task.objects, scene_slots, task.cameras, dynamic
        )

    # -- protocol -------------------------------------------------------------------------------------

    @property
    def rate_hz(self) -> float:
        """Control and camera rate [Hz]."""
        return self.config.rate_hz

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in JointState order."""
        return JOINT_NAMES

    @property
    def tick(self) -> int:
        """Number of control periods since the start."""
        return self._tick

    def now_ns(self) -> int:
        """Session-clock time of the current tick [ns]: start + tick periods, with no drift."""
        return self._start_ns + round(self._tick * 1e9 / self.config.rate_hz)

    @property
    def cameras(self) -> tuple[CameraSpec, ...]:
        """The task's cameras beyond the wrist camera (`[[camera]]`), whose frames `observe` holds."""
        return self.task.cameras

    @property
    def has_wrench(self) -> bool:
        """True where the task has a wrist force/torque sensor (`Observation.wrench` holds its samples)."""
        return self._physics is not None and self._physics.sensor is not None

    @property
    def wrench_spec(self) -> WrenchSpec | None:
        """The wrist sensor's settings (rate, noise, bias, drift, range), None without one."""
        return self.task.wrench if self.has_wrench else None

    @property
    def has_gripper(self) -> bool:
        """True where the task's tool is a gripper (`Observation.gripper` its opening, `grip` its command)."""
        return self._physics is not None and self._physics.has_gripper

    def grip(self, command: float) -> None:
        """Sets the gripper's command, 0 open to 1 closed (held until the next; nothing without a gripper)."""
        if self._physics is not None:
            self._physics.grip(command)

    @property
    def physics(self) -> Physics | None:
        """The dynamic world's stepping (sim-only access: the true contact wrench, the step count), None in a
        kinematic world."""
        return self._physics

    def observe(self) -> Observation:
        """Renders the cameras (each other camera when due) and reads the pose and joints at the current tick."""
        now = self.now_ns()
        return Observation(
            stamp_ns=now,
            image=self.render(),
            ee_pose=self.ee_pose(),
            joints=self.joint_state(),
            cameras={} if self._cameras is None else self._cameras.frames(self.data, now),
            wrench=() if self._physics is None else self._physics.take_samples(),
            gripper=None if self._physics is None else self._physics.opening(),
        )

    def command(self, twist: Twist) -> Twist:
        """Applies an end-effector-frame twist for one period; returns the twist after speed clamps."""
        applied = self.clamp_twist(twist)
        qdot = self._ik(applied.as_array())
        if self._physics is not None:  # the servo follows it over the tick's physics steps
            from .physics import steps_at

            self._physics.run(qdot, steps_at(self._tick + 1, self.config.rate_hz))
            self._forward()
            self._tick += 1
            return applied
        dt = 1.0 / self.config.rate_hz
        q = self.data.qpos[: len(JOINT_NAMES)]
        q_new = np.clip(q + qdot * dt, self._limits[:, 0], self._limits[:, 1])
        self._qvel = (q_new - q) / dt
        self.data.qpos[: len(JOINT_NAMES)] = q_new
        self._forward()
        self._tick += 1
        return applied

    def close(self) -> None:
        """Frees the offscreen renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._cameras is not None:
            self._cameras.close()

    def __enter__(self) -> SimRobot:
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self.close()

    # -- sim-only access (the teacher's privileged view, resets) ----------------------------------------

    def clamp_twist(self, twist: Twist) -> Twist:
        """Scales the linear and angular parts to the configured speed limits; non-finite becomes zero."""
        return clamp_twist(twist, self.config.max_linear_speed, self.config.max_angular_speed)

    def set_joints(self, q: tuple[float, ...] | FloatArray) -> None:
        """Teleports the arm to joint positions [rad] (clamped to the limits), at rest."""
        q_arr = np.asarray(q, dtype=np.float64).reshape(len(JOINT_NAMES))
        self.data.qpos[: len(JOINT_NAMES)] = np.clip(q_arr, self._limits[:, 0], self._limits[:, 1])
        self._qvel = np.zeros(len(JOINT_NAMES))
        if self._physics is not None:
            self._physics.hold()
        self._teleported()

    def joints_at_limit(self, margin_rad: float) -> list[str]:
        """The names of the joints within `margin_rad` of a limit."""
        q = self.data.qpos[: len(JOINT_NAMES)]
        near = np.minimum(q - self._limits[:, 0], self._limits[:, 1] - q) < margin_rad
        return [name for name, n in zip(JOINT_NAMES, near, strict=True) if n]

    def solve_ik(self, position: FloatArray, rotation: FloatArray, iterations: int = 400) -> FloatArray:
        """Joint positions [rad] putting the flange at `position` [m] with `rotation` (3x3), base frame.

        Iterates the same damped least squares the twist control uses, from the current joints, without
        moving the arm or the clock (the arm is put back afterwards).

        Raises:
            RobotError: the pose is not reached within 1 mm and 0.5 degrees (out of reach or a singularity).
        """
        from ..geometry import axis_angle

        start = self.data.qpos[: len(JOINT_NAMES)].copy()
        n = len(JOINT_NAMES)
        try:
            for _ in range(iterations):
                rot = self.ee_rotation()
                err = np.concatenate([position - self.ee_position(), axis_angle(rotation @ rot.T)])
                if np.linalg.norm(err[:3]) < 1e-3 and np.linalg.norm(err[3:]) < math.radians(0.5):
                    return np.array(self.data.qpos[:n], dtype=np.float64)
                twist_ee = np.concatenate([rot.T @ err[:3], rot.T @ err[3:]])
                q = self.data.qpos[:n] + 0.5 * self._ik(twist_ee)  # half the error per iteration
                self.data.qpos[:n] = np.clip(q, self._limits[:, 0], self._limits[:, 1])
                self._forward()
            raise RobotError(f"no joint solution reaches position {np.round(position, 3).tolist()}")
        finally:
            self.data.qpos[:n] = start
            self._forward()

    def set_object(self, name: str, xy: tuple[float, float] | FloatArray, yaw_rad: float | None = None) -> None:
        """Puts a scene object on the table at (x, y) [m], base frame, turned by `yaw_rad` (None: as it was); in a
        dynamic world an object on a free joint is put there at rest, upright."""
        if name in self._free:
            yaw = self.object_pose(name)[1] if yaw_rad is None else float(yaw_rad)
            self._yaw[name] = yaw
            joint = int(self.model.body_jntadr[self._free[name]])
            qpos, dof = int(self.model.jnt_qposadr[joint]), int(self.model.jnt_dofadr[joint])
            self.data.qpos[qpos : qpos + 7] = [float(xy[0]), float(xy[1]), 0.0, *yaw_quat(yaw)]
            self.data.qvel[dof : dof + 6] = 0.0
            self._teleported()
            return
        mocap = self._mocap[name]
        self.data.mocap_pos[mocap] = [float(xy[0]), float(xy[1]), 0.0]
        if yaw_rad is not None:
            self._yaw[name] = float(yaw_rad)
            self.data.mocap_quat[mocap] = yaw_quat(float(yaw_rad))
        self._teleported()

    def object_pose(self, name: str) -> tuple[FloatArray, float]:
        """A scene object's base centre on the table [m] and its yaw [rad] (privileged: the teacher's eyes); in a
        dynamic world an object on a free joint is where the physics has it, its yaw its turn about the vertical."""
        if name in self._free:
            if self._physics is None:  # being placed: its yaw is the one just set
                return np.array(self.data.xpos[self._free[name]], dtype=np.float64), self._yaw[name]
            w, x, y, z = self.data.xquat[self._free[name]]
            yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            return np.array(self.data.xpos[self._free[name]], dtype=np.float64), float(yaw)
        return np.array(self.data.mocap_pos[self._mocap[name]], dtype=np.float64), self._yaw[name]

    def world_state(self) -> WorldState:
        """The privileged snapshot the goal test reads (`robot.task.world.stage_met`): robot/sim/_world_state.py."""
        from ..task.world import ObjectPose
        from ._world_state import world_state

        poses = {}
        for obj in self.task.objects:
            (x, y, z), yaw = self.object_pose(obj.name)
            poses[obj.name] = ObjectPose((float(x), float(y), float(z)), float(yaw))
        return world_state(self.model, self.data, poses, self.ee_pose(), self._physics)

    def place_target(self, xy: tuple[float, float] | FloatArray, yaw_rad: float | None = None) -> None:
        """Puts the task's target object (the cup task's cup) on the table at (x, y) [m], base frame."""
        self.set_object(self._target, xy, yaw_rad)

    def target_position(self) -> FloatArray:
        """The target object's base centre on the table [m], base frame (privileged: the teacher's eyes)."""
        return self.object_pose(self._target)[0]

    def target_yaw(self) -> float:
        """The target object's turn about the vertical [rad]."""
        return self.object_pose(self._target)[1]

    def ee_rotation(self) -> FloatArray:
        """The flange's 3x3 rotation in the base frame (columns: its x, y, z axes)."""
        return np.array(self.data.site_xmat[self._site], dtype=np.float64).reshape(3, 3)

    def ee_position(self) -> FloatArray:
        """The flange position [m], base frame."""
        return np.array(self.data.site_xpos[self._site], dtype=np.float64)

    def ee_pose(self) -> Pose:
        """The flange pose in the base frame."""
        quat = quat_xyzw_from_matrix(self.ee_rotation())
        return Pose(*(float(v) for v in self.ee_position()), *(float(v) for v in quat))

    def joint_state(self) -> JointState:
        """Joint positions [rad] and the velocities [rad/s] applied over the last period."""
        return JointState(
            names=JOINT_NAMES,
            position=tuple(float(v) for v in self.data.qpos[: len(JOINT_NAMES)]),
            velocity=tuple(float(v) for v in (self._qvel if self._physics is None else self.data.qvel[:6])),
        )

    def render(self) -> np.ndarray:
        """The eye-in-hand camera frame, HxWx3 uint8 RGB."""
        if self._renderer is None:
            self._renderer = self._make_renderer()
        self._renderer.update_scene(self.data, camera=self._camera)
        image = self._renderer.render()
        return image if self._look is None else self._look.image(image)

    @property
    def scene(self) -> Scene | None:
        """The scene shown now (None: a sim without scene variation, showing the task's one scene)."""
        return None if self._look is None else self._look.scene

    def apply_scene(self, scene: Scene) -> None:
        """Shows `scene` (lights, surfaces, target, distractors around the target where it stands now, camera).

        Raises:
            RobotError: the sim was built without scene variation (`scene_slots`), or holds too few distractors.
        """
        if self._look is None:
            raise RobotError(
                "this sim shows the task's one scene: build it with scene_slots (or a task with [variation])"
            )
        self._look.apply(scene, self.target_position())
        self._forward()

    # -- internals ------------------------------------------------------------------------------------

    def render_camera(self, name: str) -> np.ndarray:
        """One of the task's other cameras' view now, HxWx3 uint8 RGB.

        Raises:
            RobotError: the task has no camera of that name.
        """
        if self._cameras is None:
            raise RobotError(f"no camera {name!r}; the task has no cameras beyond the wrist camera")
        return self._cameras.render(self.data, name)

    def _make_renderer(self) -> Any:
        return self._renderer_of(self.config.camera_height, self.config.camera_width)

    def _renderer_of(self, height: int, width: int) -> Any:
        mj = self._mj
        try:
            renderer = mj.Renderer(self.model, height, width)
        except Exception as err:  # GL back-ends fail with many exception types
            raise RobotError(
                f"cannot create the offscreen renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {err}; "
                "install EGL (libegl1), or import demotape before mujoco so MUJOCO_GL=egl takes effect"
            ) from err
        # Shadows, reflections and the skybox cost ~15x render time and teach the policy nothing.
        for flag in (mj.mjtRndFlag.mjRND_SHADOW, mj.mjtRndFlag.mjRND_REFLECTION, mj.mjtRndFlag.mjRND_SKYBOX):
            renderer.scene.flags[flag] = 0
        return renderer

    def _teleported(self) -> None:
        """Brings the data up to date after a teleport: in a dynamic world every stage (contacts, sensors)."""
        if self.task.dynamic:
            self._mj.mj_forward(self.model, self.data)
        else:
            self._forward()

    def _forward(self) -> None:
        # Kinematics alone leave the Jacobian's motion subspaces (cdof, from comPos) and the camera pose
        # (from camlight) stale; the full mj_forward would also run dynamics we do not use.
        self._mj.mj_kinematics(self.model, self.data)
        self._mj.mj_comPos(self.model, self.data)
        self._mj.mj_camlight(self.model, self.data)

    def _ik(self, twist_ee: FloatArray) -> FloatArray:
        """Joint velocities [rad/s] realising an end-effector-frame twist, by damped least squares."""
        mj = self._mj
        mj.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self._site)
        jac = np.vstack([self._jacp, self._jacr])[:, : len(JOINT_NAMES)]
        rot = self.ee_rotation()
        target = np.concatenate([rot @ twist_ee[:3], rot @ twist_ee[3:]])
        lam2 = self.config.damping**2
        qdot = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), target)
        # Scale the whole vector (not per joint) so the end-effector keeps its direction of motion.
        peak = float(np.max(np.abs(qdot)))
        if peak > self.config.max_joint_speed:
            qdot *= self.config.max_joint_speed / peak
        return qdot
