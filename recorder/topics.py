"""The topics of a demotape session: names and ROS 2 types are part of the file format (docs/format.md)."""

from __future__ import annotations

from typing import NamedTuple

# The metadata records of a session file (docs/format.md): the session's settings, written first, and its
# summary, written at the end (absent from a crashed file).
SESSION_METADATA = "demotape.session"
SUMMARY_METADATA = "demotape.summary"


class TopicSpec(NamedTuple):
    """A topic of a session file: its name, ROS 2 message type and what it carries."""

    name: str
    msgtype: str
    description: str


# The camera topic's JPEG quality where a config does not say (a deploy loop shows the policy its frames at the
# session's quality: LoopConfig.frames_as_recorded).
DEFAULT_JPEG_QUALITY = 90
IMAGE = TopicSpec("/camera/image/compressed", "sensor_msgs/msg/CompressedImage", "eye-in-hand camera, JPEG")
TELEOP_TWIST = TopicSpec("/teleop/twist", "geometry_msgs/msg/TwistStamped", "the teacher's command, ee frame")
SAFETY_TWIST = TopicSpec("/safety/twist", "geometry_msgs/msg/TwistStamped", "the safety term, ee frame")
ROBOT_TWIST = TopicSpec("/robot/twist", "geometry_msgs/msg/TwistStamped", "the twist applied (t_final), ee frame")
POLICY_TWIST = TopicSpec("/policy/twist", "geometry_msgs/msg/TwistStamped", "the network's output (deploy only)")
EE_POSE = TopicSpec("/robot/ee_pose", "geometry_msgs/msg/PoseStamped", "flange pose in the base frame")
JOINT_STATES = TopicSpec("/robot/joint_states", "sensor_msgs/msg/JointState", "joint positions and velocities")
RECORDING = TopicSpec("/teleop/recording", "std_msgs/msg/Bool", "record button, on change and at 1 Hz")

# Every session may carry events (a device lost or back, a takeover, a robot fault), as JSON text
# {"kind": ..., "message": ...}; deploy sessions also mark the operator's takeovers (HG-DAgger corrections).
EVENTS = TopicSpec("/events", "std_msgs/msg/String", "session events as JSON {kind, message}")
INTERVENTION = TopicSpec(
    "/teleop/intervention", "std_msgs/msg/Bool", "operator has taken over from the policy, on change and at 1 Hz"
)

TELEOP_TOPICS: tuple[TopicSpec, ...] = (
    IMAGE,
    TELEOP_TWIST,
    SAFETY_TWIST,
    ROBOT_TWIST,
    EE_POSE,
    JOINT_STATES,
    RECORDING,
    EVENTS,
)
DEPLOY_TOPICS: tuple[TopicSpec, ...] = (*TELEOP_TOPICS, POLICY_TWIST, INTERVENTION)

# Frame ids in message headers. The flange frame (UR "tool0") is also the camera's optical frame up to a
# 31 mm offset along z: x right, y down, z forward, as ROS optical frames are.
BASE_FRAME = "base"
EE_FRAME = "tool0"
CAMERA_FRAME = "eye_in_hand_optical"

# Sim only: where the cup is (the teacher's privileged view), on change and at 1 Hz.
CUP_POSE = TopicSpec("/world/cup_pose", "geometry_msgs/msg/PoseStamped", "cup base pose (sim only)")
SIM_TELEOP_TOPICS: tuple[TopicSpec, ...] = (*TELEOP_TOPICS, CUP_POSE)

# Sim sessions of a varied scene only (a task with [variation], a deployment condition): the scene's concrete
# values as JSON text (`robot.Scene.to_dict()`), when the session starts and at every change.
SCENE = TopicSpec("/scene", "std_msgs/msg/String", "the scene shown, JSON, on change (varied scenes only)")
