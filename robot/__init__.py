"""The robot room: the MuJoCo world, the safety workspace, the scripted teacher and the robot protocol."""

from __future__ import annotations

from .command import Command, CommandSource, Event
from .errors import RobotError
from .goal import GoalError, GoalSpec, at_goal, goal_error
from .protocol import Robot
from .safety import Cylinder, Plane, Sphere, TiltLimit, Workspace, load_workspace
from .sim import HOME_JOINTS, SimConfig, SimRobot
from .teacher import Phase, ScriptedTeacher, TeacherAction, TeacherConfig, TeacherSource
from .types import ZERO_TWIST, JointState, Observation, Pose, Twist

__all__ = [
    "Command",
    "CommandSource",
    "Cylinder",
    "Event",
    "GoalError",
    "GoalSpec",
    "HOME_JOINTS",
    "JointState",
    "Observation",
    "Phase",
    "Plane",
    "Pose",
    "Robot",
    "RobotError",
    "ScriptedTeacher",
    "SimConfig",
    "SimRobot",
    "Sphere",
    "TeacherAction",
    "TeacherConfig",
    "TeacherSource",
    "TiltLimit",
    "Twist",
    "Workspace",
    "ZERO_TWIST",
    "at_goal",
    "goal_error",
    "load_workspace",
]
