"""ROS 2 message encoding for session files: `ros2msg` schemas and CDR payloads from rosbags' typestore.

Readers of any ROS 2 MCAP (Foxglove, Rerun, ros2 bag, rosbags) decode these without demotape.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from demotape.robot import JointState, Pose, Twist
from demotape.robot.types import Wrench

from .errors import RecorderError

# rosbag2 stores each channel's offered QoS; this is its serialisation of a reliable, volatile publisher
# (the rosbag2 Humble layout), so `ros2 bag play` republishes with sensible QoS.
OFFERED_QOS = """- history: 3
  depth: 0
  reliability: 1
  durability: 2
  deadline:
    sec: 2147483647
    nsec: 4294967295
  lifespan:
    sec: 2147483647
    nsec: 4294967295
  liveliness: 1
  liveliness_lease_duration:
    sec: 2147483647
    nsec: 4294967295
  avoid_ros_namespace_conventions: false"""


@cache
def typestore() -> Any:
    """The ROS 2 Humble typestore (the message definitions recorded in every schema)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def schema_text(msgtype: str) -> bytes:
    """The `ros2msg` schema of a message type: its definition followed by its dependencies'."""
    try:
        text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    except KeyError:
        raise RecorderError(f"unknown ROS 2 message type {msgtype!r}") from None
    return str(text).encode()


def serialize(msg: Any, msgtype: str) -> bytes:
    """CDR bytes of a message."""
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """A message object from CDR bytes.

    Raises:
        RecorderError: the type is unknown, or the bytes are not a valid message of it.
    """
    store = typestore()
    if msgtype not in store.types:
        raise RecorderError(f"unknown ROS 2 message type {msgtype!r}")
    try:
        return store.deserialize_cdr(data, msgtype)
    except Exception as err:  # rosbags' decoder raises assorted types on truncated or corrupt bytes
        raise RecorderError(f"corrupt {msgtype} message ({len(data)} bytes): {type(err).__name__}: {err}") from None


def _header(stamp_ns: int, frame_id: str) -> Any:
    t = typestore().types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id)


def stamp_ns(msg: Any, log_time: int | None = None) -> int:
    """A stamped message's header time [ns]; with `log_time`, the message's log time [ns] where it has no
    header or a zero stamp (a publisher that never set it).

    Raises:
        AttributeError: the message has no header and no `log_time` is given.
    """
    header = getattr(msg, "header", None)
    if header is None and log_time is not None:
        return log_time
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return stamp if log_time is None else stamp or log_time


def compressed_image(stamp: int, frame_id: str, jpeg: bytes) -> bytes:
    """CDR of a sensor_msgs/msg/CompressedImage holding JPEG bytes."""
    t = typestore().types
    msg = t["sensor_msgs/msg/CompressedImage"](_header(stamp, frame_id), "jpeg", np.frombuffer(jpeg, np.uint8))
    return serialize(msg, "sensor_msgs/msg/CompressedImage")


def twist_stamped(stamp: int, frame_id: str, twist: Twist) -> bytes:
    """CDR of a geometry_msgs/msg/TwistStamped."""
    t = typestore().types
    vec = t["geometry_msgs/msg/Vector3"]
    body = t["geometry_msgs/msg/Twist"](vec(*twist[:3]), vec(*twist[3:]))
    return serialize(
        t["geometry_msgs/msg/TwistStamped"](_header(stamp, frame_id), body), "geometry_msgs/msg/TwistStamped"
    )


def pose_stamped(stamp: int, frame_id: str, pose: Pose) -> bytes:
    """CDR of a geometry_msgs/msg/PoseStamped (quaternion x, y, z, w as in ROS)."""
    t = typestore().types
    body = t["geometry_msgs/msg/Pose"](
        t["geometry_msgs/msg/Point"](pose.x, pose.y, pose.z),
        t["geometry_msgs/msg/Quaternion"](pose.qx, pose.qy, pose.qz, pose.qw),
    )
    return serialize(
        t["geometry_msgs/msg/PoseStamped"](_header(stamp, frame_id), body), "geometry_msgs/msg/PoseStamped"
    )


def joint_state(stamp: int, joints: JointState) -> bytes:
    """CDR of a sensor_msgs/msg/JointState (no efforts)."""
    t = typestore().types
    msg = t["sensor_msgs/msg/JointState"](
        _header(stamp, ""),
        list(joints.names),
        np.asarray(joints.position, dtype=np.float64),
        np.asarray(joints.velocity, dtype=np.float64),
        np.zeros(0, dtype=np.float64),
    )
    return serialize(msg, "sensor_msgs/msg/JointState")


def bool_msg(value: bool) -> bytes:
    """CDR of a std_msgs/msg/Bool."""
    return serialize(typestore().types["std_msgs/msg/Bool"](data=bool(value)), "std_msgs/msg/Bool")


def string_msg(value: str) -> bytes:
    """CDR of a std_msgs/msg/String."""
    return serialize(typestore().types["std_msgs/msg/String"](data=str(value)), "std_msgs/msg/String")


def wrench_stamped(stamp: int, frame_id: str, wrench: Wrench) -> bytes:
    """CDR of a geometry_msgs/msg/WrenchStamped (force [N], torque [N m])."""
    t = typestore().types
    vec = t["geometry_msgs/msg/Vector3"]
    body = t["geometry_msgs/msg/Wrench"](vec(*wrench[:3]), vec(*wrench[3:]))
    return serialize(
        t["geometry_msgs/msg/WrenchStamped"](_header(stamp, frame_id), body), "geometry_msgs/msg/WrenchStamped"
    )


def float64_msg(value: float) -> bytes:
    """CDR of a std_msgs/msg/Float64."""
    return serialize(typestore().types["std_msgs/msg/Float64"](data=float(value)), "std_msgs/msg/Float64")


def named_joint(stamp: int, name: str, position: float, velocity: float = 0.0) -> bytes:
    """CDR of a sensor_msgs/msg/JointState of one joint (the gripper's opening [m])."""
    t = typestore().types
    msg = t["sensor_msgs/msg/JointState"](
        _header(stamp, ""),
        [name],
        np.array([position], dtype=np.float64),
        np.array([velocity], dtype=np.float64),
        np.zeros(0, dtype=np.float64),
    )
    return serialize(msg, "sensor_msgs/msg/JointState")


def camera_info_msg(stamp: int, frame_id: str, width: int, height: int, intrinsics: tuple[float, ...]) -> bytes:
    """CDR of a sensor_msgs/msg/CameraInfo of an undistorted pinhole, intrinsics (fx, fy, cx, cy) [px]."""
    t = typestore().types
    fx, fy, cx, cy = intrinsics
    k = np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=np.float64)
    p = np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0], dtype=np.float64)
    msg = t["sensor_msgs/msg/CameraInfo"](
        header=_header(stamp, frame_id),
        height=int(height),
        width=int(width),
        distortion_model="plumb_bob",
        d=np.zeros(5, dtype=np.float64),
        k=k,
        r=np.array([1, 0, 0, 0, 1, 0, 0, 0, 1], dtype=np.float64),
        p=p,
        binning_x=0,
        binning_y=0,
        roi=t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )
    return serialize(msg, "sensor_msgs/msg/CameraInfo")
