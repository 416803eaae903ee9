"""A learnable toy session with a second camera, the wrist wrench and a gripper: the chunk policy's fixture.

Demos of 30 frames with 6-frame pauses, as `write_toy_session`'s. Within a demo a square walks across the wrist
image (its column p = p0 + 0.01 j at the demo's j-th frame) and another across the scene camera's (q = q0 +
0.01 j), so vx = p - 0.5 follows the wrist image, vy = q - 0.5 the scene's, and the next frames' twists follow
from this one's; fz is -4 N while the gripper is closed (from the demo's 15th frame on) and 0 before: the
gripper command is told by the wrench and by nothing in the images. The flange drifts along x, and its y is
0.1 q0: each demo's own, so the splits' pose statistics differ.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from mcap.writer import Writer

from demotape.recorder import ros2
from demotape.robot import Pose, Twist
from demotape.robot.types import Wrench

PERIOD = round(1e9 / 30)
DEMO, PAUSE = 30, 6
CLOSE_AT = 15  # the frame of a demo from which the gripper is closed and the wrench reads fz = -4 N

_TOPICS = (
    ("/camera/image/compressed", "sensor_msgs/msg/CompressedImage"),
    ("/camera/scene/image/compressed", "sensor_msgs/msg/CompressedImage"),
    ("/teleop/twist", "geometry_msgs/msg/TwistStamped"),
    ("/teleop/recording", "std_msgs/msg/Bool"),
    ("/robot/ee_pose", "geometry_msgs/msg/PoseStamped"),
    ("/wrench", "geometry_msgs/msg/WrenchStamped"),
    ("/gripper/command", "std_msgs/msg/Float64"),
    ("/gripper/state", "sensor_msgs/msg/JointState"),
)


def _frame(position: float, size: int, background: int) -> bytes:
    image = np.full((size, size, 3), background, np.uint8)
    col = int(np.clip(position, 0, 1) * (size - 12))
    image[size // 2 - 6 : size // 2 + 6, col : col + 12] = 255
    return cv2.imencode(".jpg", image)[1].tobytes()


def write_chunk_session(
    path: Path,
    frames: int = 216,
    size: int = 64,
    seed: int = 0,
    gripper: bool = True,
    metadata: dict[str, str] | None = None,
) -> Path:
    """Writes the session (see the module docstring) to `path`; 216 frames are 6 demos; without `gripper`, no
    gripper topics (the push task's sensors: a wrist and a scene camera, the wrench); `metadata`: more
    `demotape.session` keys (a task's: `tests._tasks.session_keys`)."""
    rng = np.random.default_rng(seed)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="toy")
        w.add_metadata(
            "demotape.session", {"session_id": f"{seed + 7:032d}", "format_version": "2", **(metadata or {})}
        )
        ids = {}
        for topic, msgtype in _TOPICS if gripper else [t for t in _TOPICS if not t[0].startswith("/gripper")]:
            schema = w.register_schema(msgtype, "ros2msg", ros2.schema_text(msgtype))
            ids[topic] = w.register_channel(topic, "cdr", schema)
        p0 = q0 = 0.0
        for k in range(frames):
            s = 1_000_000_000_000 + k * PERIOD
            j = k % (DEMO + PAUSE)
            if j == 0:
                p0, q0 = (float(v) for v in rng.uniform(0.1, 0.6, size=2))
            p, q = p0 + 0.01 * j, q0 + 0.01 * j
            closed = j >= CLOSE_AT
            w.add_message(ids["/wrench"], s - PERIOD // 2, ros2.wrench_stamped(s - PERIOD // 2, "tool0", Wrench()), s)
            wrench = Wrench(fz=-4.0 if closed else 0.0, tx=0.01 * j)
            w.add_message(ids["/wrench"], s, ros2.wrench_stamped(s, "tool0", wrench), s)
            if gripper:
                w.add_message(ids["/gripper/command"], s, ros2.float64_msg(float(closed)), s)
                w.add_message(ids["/gripper/state"], s, ros2.named_joint(s, "gripper", 0.02 if closed else 0.08), s)
            pose = Pose(0.4 + 0.001 * j, 0.1 * q0, 0.3, 1.0, 0.0, 0.0, 0.0)
            w.add_message(ids["/robot/ee_pose"], s, ros2.pose_stamped(s, "base", pose), s)
            w.add_message(
                ids["/camera/scene/image/compressed"], s, ros2.compressed_image(s, "scene", _frame(q, size, 90)), s
            )
            w.add_message(ids["/camera/image/compressed"], s, ros2.compressed_image(s, "cam", _frame(p, size, 60)), s)
            w.add_message(ids["/teleop/twist"], s, ros2.twist_stamped(s, "tool0", Twist(p - 0.5, q - 0.5)), s)
            if j in (0, DEMO):
                w.add_message(ids["/teleop/recording"], s, ros2.bool_msg(j == 0), s)
        w.finish()
    return path
