"""The topics of a demotape session, the registry every reader and writer uses (docs/format.md).

Each topic is declared once, here: its name and ROS 2 type (part of the file format), the other types readers
accept on that name, its decoder (a decoded message to one row: a fixed-width float row, the image's JPEG bytes,
or text) and hints the other rooms interpret (what kind of series it is, its column names, its short label).
The writers register and fill these names and types (`SessionWriter`, `TickWriter`); `read_session`
(`recorder/read.py`) decodes through them. Adding a topic is one entry and its decoder (CONTRIBUTING.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from demotape.robot import TWIST_AXES
from demotape.robot.types import WRENCH_AXES

# The metadata records of a session file (docs/format.md): the session's settings, written first, and its
# summary, written at the end (absent from a crashed file).
SESSION_METADATA = "demotape.session"
SUMMARY_METADATA = "demotape.summary"

# What a decoder makes of one message: a row of floats (one per column), JPEG bytes, text, or None where the
# message decodes but holds nothing usable (a joint state without the arm's six joints).
Value = tuple[float, ...] | bytes | str | None
Decoder = Callable[[Any], Value]

POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")  # position [m], quaternion x y z w (ROS order)


class TopicSpec(NamedTuple):
    """A topic of a session file.

    Attributes:
        name: the topic name (part of the format).
        msgtype: its ROS 2 message type, the one the writers use.
        description: what it carries, for a person.
        accepts: other ROS 2 types a reader accepts on this name (decoded by the same decoder).
        decode: the decoder: a deserialized message to one row (`Value`); None where nothing reads the topic.
        kind: what kind of series it is: "image", "twist", "pose", "joints", "flag" or "text" (a new kind of
            sensor may bring its own; readers that do not know a kind skip it).
        columns: the names of a float row's values; () for bytes and text.
        label: the short name a reader shows the series by (the player's twist sources), "" for none.
    """

    name: str
    msgtype: str
    description: str
    accepts: tuple[str, ...] = ()
    decode: Decoder | None = None
    kind: str = ""
    columns: tuple[str, ...] = ()
    label: str = ""

    @property
    def types(self) -> tuple[str, ...]:
        """Every ROS 2 type a reader accepts on this topic: its own first."""
        return (self.msgtype, *self.accepts)


def jpeg_bytes(msg: Any) -> bytes:
    """A sensor_msgs/msg/CompressedImage's bytes as recorded (JPEG in a demotape session)."""
    return bytes(msg.data.tobytes())


def twist_row(msg: Any) -> tuple[float, ...]:
    """(vx, vy, vz, wx, wy, wz) [m/s, rad/s] of a TwistStamped or a bare Twist."""
    b = getattr(msg, "twist", msg)
    return (b.linear.x, b.linear.y, b.linear.z, b.angular.x, b.angular.y, b.angular.z)


def pose_row(msg: Any) -> tuple[float, ...]:
    """(x, y, z, qx, qy, qz, qw) [m] of a PoseStamped."""
    p, q = msg.pose.position, msg.pose.orientation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def ur_joint_row(msg: Any) -> tuple[float, ...] | None:
    """The six UR joint positions [rad] of a JointState in UR order (by name when named), or None if not six."""
    from demotape.robot.arm import JOINT_NAMES

    position = [float(p) for p in msg.position]
    names = list(msg.name)
    if names and set(JOINT_NAMES) <= set(names):
        return tuple(position[names.index(n)] for n in JOINT_NAMES)
    return tuple(position) if len(position) == len(JOINT_NAMES) else None


def wrench_row(msg: Any) -> tuple[float, ...]:
    """(fx, fy, fz, tx, ty, tz) [N, N m] of a WrenchStamped or a bare Wrench."""
    b = getattr(msg, "wrench", msg)
    return (b.force.x, b.force.y, b.force.z, b.torque.x, b.torque.y, b.torque.z)


def number_row(msg: Any) -> tuple[float, ...]:
    """A std_msgs/msg/Float64 as (value,)."""
    return (float(msg.data),)


def gripper_row(msg: Any) -> tuple[float, ...] | None:
    """The gripper's opening [m] of a JointState: its `gripper` joint, or its only joint; None otherwise."""
    position = [float(p) for p in msg.position]
    names = list(msg.name)
    if GRIPPER_JOINT in names:
        return (position[names.index(GRIPPER_JOINT)],)
    return (position[0],) if len(position) == 1 else None


def camera_info_row(msg: Any) -> tuple[float, ...]:
    """(width, height, fx, fy, cx, cy) [px] of a sensor_msgs/msg/CameraInfo."""
    k = [float(v) for v in msg.k]
    return (float(msg.width), float(msg.height), k[0], k[4], k[2], k[5])


def flag_row(msg: Any) -> tuple[float, ...]:
    """A std_msgs/msg/Bool as (1.0,) or (0.0,)."""
    return (float(msg.data),)


def text(msg: Any) -> str:
    """A std_msgs/msg/String's text."""
    return str(msg.data)


TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
# A bare geometry_msgs/msg/Twist (no header) is read on every twist topic: other ROS 2 tools publish it.
BARE_TWIST = "geometry_msgs/msg/Twist"

# The camera topic's JPEG quality where a config does not say (a deploy loop shows the policy its frames at the
# session's quality: LoopConfig.frames_as_recorded).
DEFAULT_JPEG_QUALITY = 90
IMAGE = TopicSpec(
    "/camera/image/compressed",
    "sensor_msgs/msg/CompressedImage",
    "eye-in-hand camera, JPEG",
    decode=jpeg_bytes,
    kind="image",
)
TELEOP_TWIST = TopicSpec(
    "/teleop/twist",
    TWIST_STAMPED,
    "the teacher's command, ee frame",
    accepts=(BARE_TWIST,),
    decode=twist_row,
    kind="twist",
    columns=TWIST_AXES,
    label="teleop",
)
SAFETY_TWIST = TELEOP_TWIST._replace(name="/safety/twist", description="the safety term, ee frame", label="safety")
ROBOT_TWIST = TELEOP_TWIST._replace(
    name="/robot/twist", description="the twist applied (t_final), ee frame", label="applied"
)
POLICY_TWIST = TELEOP_TWIST._replace(
    name="/policy/twist", description="the network's output (deploy only)", label="policy"
)
EE_POSE = TopicSpec(
    "/robot/ee_pose",
    POSE_STAMPED,
    "flange pose in the base frame",
    decode=pose_row,
    kind="pose",
    columns=POSE_COLUMNS,
)
JOINT_STATES = TopicSpec(
    "/robot/joint_states",
    "sensor_msgs/msg/JointState",
    "joint positions and velocities",
    decode=ur_joint_row,
    kind="joints",
    columns=("q1", "q2", "q3", "q4", "q5", "q6"),  # positions [rad] in UR order, shoulder pan first
)
RECORDING = TopicSpec(
    "/teleop/recording",
    "std_msgs/msg/Bool",
    "record button, on change and at 1 Hz",
    decode=flag_row,
    kind="flag",
    columns=("on",),
)

# Every session may carry events (a device lost or back, a takeover, a robot fault), as JSON text
# {"kind": ..., "message": ...}; deploy sessions also mark the operator's takeovers (HG-DAgger corrections).
EVENTS = TopicSpec("/events", "std_msgs/msg/String", "session events as JSON {kind, message}", decode=text, kind="text")
INTERVENTION = RECORDING._replace(
    name="/teleop/intervention", description="operator has taken over from the policy, on change and at 1 Hz"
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
TARGET_POSE = EE_POSE._replace(name="/world/cup_pose", description="cup base pose (sim only)")
SIM_TELEOP_TOPICS: tuple[TopicSpec, ...] = (*TELEOP_TOPICS, TARGET_POSE)

# Sim sessions of a varied scene only (a task with [variation], a deployment condition): the scene's concrete
# values as JSON text (`robot.Scene.to_dict()`), when the session starts and at every change.
SCENE = EVENTS._replace(name="/scene", description="the scene shown, JSON, on change (varied scenes only)")

# The wrist force/torque sensor (a robot with one): the wrench the world exerts on the tool, in the tool mount's
# frame (`tool0`), the tool's weight compensated, one message per sensor sample (125 Hz or more), stamped
# with the sample's time.
WRENCH_FRAME = EE_FRAME
WRENCH = TopicSpec(
    "/wrench",
    "geometry_msgs/msg/WrenchStamped",
    "wrist force/torque, tool frame, tool weight compensated, each sample",
    accepts=("geometry_msgs/msg/Wrench",),
    decode=wrench_row,
    kind="wrench",
    columns=WRENCH_AXES,
)
# A gripper (a task with a `[tool]` of kind gripper): the command each tick, in [0, 1] (0 open, 1 closed), and
# the measured opening between the fingers [m] as the `gripper` joint of a JointState, each tick.
GRIPPER_JOINT = "gripper"
GRIPPER_COMMAND = TopicSpec(
    "/gripper/command",
    "std_msgs/msg/Float64",
    "gripper command, 0 open to 1 closed, each tick",
    decode=number_row,
    kind="gripper",
    columns=("command",),
)
GRIPPER_STATE = TopicSpec(
    "/gripper/state",
    "sensor_msgs/msg/JointState",
    "gripper opening [m] (joint `gripper`), each tick",
    decode=gripper_row,
    kind="gripper_opening",
    columns=("opening",),
)

# Cameras other than the wrist camera (a task's `[[camera]]`, a real arm's named cameras): each its JPEG frames
# and, with each frame, its intrinsics, on topics named for the camera.
CAMERA_PREFIX = "/camera/"
_IMAGE_SUFFIX = "/image/compressed"
_INFO_SUFFIX = "/camera_info"


def camera_image(name: str) -> TopicSpec:
    """The image topic of the camera `name` (`/camera/NAME/image/compressed`)."""
    return IMAGE._replace(name=f"{CAMERA_PREFIX}{name}{_IMAGE_SUFFIX}", description=f"camera {name}, JPEG")


def camera_info(name: str) -> TopicSpec:
    """The intrinsics topic of the camera `name` (`/camera/NAME/camera_info`), one message with each frame."""
    return TopicSpec(
        f"{CAMERA_PREFIX}{name}{_INFO_SUFFIX}",
        "sensor_msgs/msg/CameraInfo",
        f"camera {name} intrinsics, with each frame",
        decode=camera_info_row,
        kind="camera_info",
        columns=("width", "height", "fx", "fy", "cx", "cy"),
    )


def camera_optical_frame(name: str) -> str:
    """The frame id of a named camera's images (`NAME_optical`)."""
    return f"{name}_optical"


def camera_of(topic: str) -> str | None:
    """The camera a topic belongs to (`/camera/NAME/...` -> NAME), None for the wrist camera and other topics."""
    if not topic.startswith(CAMERA_PREFIX):
        return None
    for suffix in (_IMAGE_SUFFIX, _INFO_SUFFIX):
        name = topic[len(CAMERA_PREFIX) : -len(suffix)]
        if topic.endswith(suffix) and name and "/" not in name:
            return name
    return None


def camera_topics(names: tuple[str, ...]) -> tuple[TopicSpec, ...]:
    """Each named camera's image and intrinsics topics, in order."""
    return tuple(spec for n in names for spec in (camera_image(n), camera_info(n)))


def sensor_topics(cameras: tuple[str, ...] = (), wrench: bool = False, gripper: bool = False) -> tuple[TopicSpec, ...]:
    """The topics a session of a robot with these sensors adds to its kind's."""
    return (
        *camera_topics(cameras),
        *((WRENCH,) if wrench else ()),
        *((GRIPPER_COMMAND, GRIPPER_STATE) if gripper else ()),
    )


def resolve(name: str) -> TopicSpec | None:
    """The registry entry of a topic name, a named camera's too; None for a name the format does not have."""
    spec = TOPICS.get(name)
    if spec is not None:
        return spec
    camera = camera_of(name)
    if camera is None:
        return None
    return camera_image(camera) if name.endswith(_IMAGE_SUFFIX) else camera_info(camera)


# The registry: every topic a session file may hold, by name (and every named camera's: `resolve`).
TOPICS: dict[str, TopicSpec] = {
    spec.name: spec for spec in (*DEPLOY_TOPICS, TARGET_POSE, SCENE, WRENCH, GRIPPER_COMMAND, GRIPPER_STATE)
}
# The twist topics in the order the player lists their sources.
TWISTS: tuple[TopicSpec, ...] = (TELEOP_TWIST, SAFETY_TWIST, ROBOT_TWIST, POLICY_TWIST)
