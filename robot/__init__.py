"""The robot room: the MuJoCo world, the safety workspace, the scripted teacher, the robot protocol and the
real backends (a UR arm over RTDE, an OpenCV wrist camera)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .arm import HOME_JOINTS, JOINT_NAMES
    from .backends import open_robot, workspace_path
    from .command import Command, CommandSource, Event
    from .config import BACKENDS, TeacherConfig
    from .errors import RobotError
    from .hardware.camera import CameraConfig, Frame, OpenCVCamera
    from .hardware.ur import RtdeLink, UrRobot, connect_rtde
    from .hardware.ur_config import UrConfig, load_ur_config
    from .policy_source import ObservationPolicy, PolicyFn, PolicySource
    from .protocol import Robot
    from .safety import Cylinder, Plane, Sphere, TiltLimit, Workspace, load_workspace
    from .sim.robot import SimConfig, SimRobot
    from .task.goal import GoalError, GoalSpec, at_goal, goal_error
    from .task.load import DEFAULT_TASK, Task, TaskError, builtin_names, load_task, scene_from_dict, task_from_dict
    from .task.scene import CameraFx, Distractor, Light, Scene, Surface, VariationSpec
    from .task.spec import StartPose
    from .teacher import Phase, ScriptedTeacher, TeacherAction, TeacherSource
    from .types import TWIST_AXES, ZERO_TWIST, JointState, Observation, Pose, Twist, down_in_flange

__all__ = [
    "BACKENDS",
    "CameraConfig",
    "CameraFx",
    "Command",
    "CommandSource",
    "Cylinder",
    "DEFAULT_TASK",
    "Distractor",
    "Event",
    "Frame",
    "GoalError",
    "GoalSpec",
    "HOME_JOINTS",
    "JOINT_NAMES",
    "JointState",
    "Light",
    "Observation",
    "ObservationPolicy",
    "OpenCVCamera",
    "Phase",
    "Plane",
    "PolicyFn",
    "PolicySource",
    "Pose",
    "Robot",
    "RobotError",
    "RtdeLink",
    "Scene",
    "ScriptedTeacher",
    "SimConfig",
    "SimRobot",
    "Sphere",
    "StartPose",
    "Surface",
    "TWIST_AXES",
    "Task",
    "TaskError",
    "TeacherAction",
    "TeacherConfig",
    "TeacherSource",
    "TiltLimit",
    "Twist",
    "UrConfig",
    "UrRobot",
    "VariationSpec",
    "Workspace",
    "ZERO_TWIST",
    "at_goal",
    "builtin_names",
    "connect_rtde",
    "down_in_flange",
    "goal_error",
    "load_task",
    "load_ur_config",
    "load_workspace",
    "open_robot",
    "scene_from_dict",
    "task_from_dict",
    "workspace_path",
]

__getattr__, __dir__ = exports(__name__, __file__)
