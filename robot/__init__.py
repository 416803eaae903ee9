"""The robot room: the MuJoCo world, the safety workspace, the scripted teacher, the robot protocol and the
real backends (a UR arm over RTDE, an OpenCV wrist camera)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from .backends import open_robot, workspace_path
    from .camera import CameraConfig, Frame, OpenCVCamera
    from .command import Command, CommandSource, Event
    from .config import BACKENDS, TeacherConfig
    from .errors import RobotError
    from .goal import GoalError, GoalSpec, at_goal, goal_error
    from .policy_source import PolicyFn, PolicySource
    from .protocol import Robot
    from .safety import Cylinder, Plane, Sphere, TiltLimit, Workspace, load_workspace
    from .scene import CameraFx, Distractor, Light, Scene, Surface, VariationSpec
    from .sim import HOME_JOINTS, SimConfig, SimRobot
    from .task import (
        DEFAULT_TASK,
        StartPose,
        Task,
        TaskError,
        builtin_names,
        load_task,
        scene_from_dict,
        task_from_dict,
    )
    from .teacher import Phase, ScriptedTeacher, TeacherAction, TeacherSource
    from .types import TWIST_AXES, ZERO_TWIST, JointState, Observation, Pose, Twist, down_in_flange
    from .ur import RtdeLink, UrRobot, connect_rtde
    from .ur_config import UrConfig, load_ur_config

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
    "JointState",
    "Light",
    "Observation",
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
