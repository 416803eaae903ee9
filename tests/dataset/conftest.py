"""Tiny ROS 2 inputs built in code: bare .mcap files and rosbag2 directories, with stamps under control."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.writer import Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as BagWriter

from demotape.recorder import ros2
from demotape.robot import Pose, Twist

PERIOD = round(1e9 / 30)


@dataclass
class Spec:
    """What a synthetic input holds: n frames at 30 Hz from start_ns, and what goes wrong."""

    start_ns: int = 1_000_000_000_000
    frames: int = 90
    size: int = 32
    button: list[tuple[int, bool]] | None = None  # (frame index, state) changes; None: no button topic
    image_type: str = "compressed"  # or "rgb8", "bgr8", "mono8"
    twist_type: str = "stamped"  # or "bare"
    twist_offset_ns: int = 0  # twist stamp relative to the image stamp
    nan_twists: tuple[int, ...] = ()
    corrupt_images: tuple[int, ...] = ()
    swap: tuple[int, ...] = ()  # frame indices whose image stamp is swapped with the next one's
    extra_twist_topic: bool = False
    poses: bool = True
    session_id: str | None = None  # writes demotape.session metadata when set
    metadata: dict[str, str] = field(default_factory=dict)  # more demotape.session keys (a task's)
    skip_twists: tuple[int, ...] = field(default_factory=tuple)

    def stamp(self, k: int) -> int:
        return self.start_ns + k * PERIOD


def _image(spec: Spec, k: int) -> tuple[str, object]:
    t = ros2.typestore().types
    rng = np.random.default_rng(k)
    rgb = rng.integers(0, 255, (spec.size, spec.size, 3), dtype=np.uint8)
    stamp = spec.stamp(k + 1 if k in spec.swap else k - 1 if k - 1 in spec.swap else k)
    sec, nsec = divmod(stamp, 1_000_000_000)
    header = t["std_msgs/msg/Header"](t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), "cam")
    if spec.image_type == "compressed":
        jpeg = cv2.imencode(".jpg", rgb)[1].tobytes()
        if k in spec.corrupt_images:
            jpeg = jpeg[: len(jpeg) // 2]
        msg = t["sensor_msgs/msg/CompressedImage"](header, "jpeg", np.frombuffer(jpeg, np.uint8))
        return "sensor_msgs/msg/CompressedImage", msg
    channels = 1 if spec.image_type == "mono8" else 3
    data = rgb[:, :, :channels].reshape(-1)
    msg = t["sensor_msgs/msg/Image"](header, spec.size, spec.size, spec.image_type, 0, spec.size * channels, data)
    return "sensor_msgs/msg/Image", msg


def messages(spec: Spec) -> list[tuple[str, str, int, bytes]]:
    """(topic, msgtype, log_time, cdr) in log order."""
    t = ros2.typestore().types
    out = []
    twist_type = "geometry_msgs/msg/TwistStamped" if spec.twist_type == "stamped" else "geometry_msgs/msg/Twist"
    for k in range(spec.frames):
        s = spec.stamp(k)
        msgtype, img = _image(spec, k)
        out.append(("/cam/image", msgtype, s, ros2.serialize(img, msgtype)))
        value = float("nan") if k in spec.nan_twists else 0.01 * k
        twist = Twist(value, -0.5 * value, 0.002, 0.0, 0.1, -0.01 * k)
        ts = s + spec.twist_offset_ns
        if k not in spec.skip_twists:
            if spec.twist_type == "stamped":
                out.append(("/cmd_vel", twist_type, ts, ros2.twist_stamped(ts, "tool0", twist)))
            else:
                vec = t["geometry_msgs/msg/Vector3"]
                bare = t["geometry_msgs/msg/Twist"](vec(*twist[:3]), vec(*twist[3:]))
                out.append(("/cmd_vel", twist_type, ts, ros2.serialize(bare, twist_type)))
        if spec.extra_twist_topic:
            out.append(("/other_twist", "geometry_msgs/msg/TwistStamped", s, ros2.twist_stamped(s, "tool0", twist)))
        if spec.poses:
            out.append(
                ("/pose", "geometry_msgs/msg/PoseStamped", s, ros2.pose_stamped(s, "base", Pose(k, 0, 0, 0, 0, 0, 1)))
            )
        for frame, state in spec.button or []:
            if frame == k:
                out.append(("/teleop/recording", "std_msgs/msg/Bool", s, ros2.bool_msg(state)))
    return out


@pytest.fixture
def ros2_mcap(tmp_path: Path) -> Callable[..., Path]:
    """Factory: writes a bare ROS 2 .mcap from a Spec (keyword overrides) and returns its path."""
    counter = iter(range(1000))

    def _make(**kwargs: object) -> Path:
        spec = Spec(**kwargs)  # type: ignore[arg-type]
        path = tmp_path / f"in{next(counter)}.mcap"
        with open(path, "wb") as f:
            w = Writer(f)
            w.start(profile="ros2", library="test")
            if spec.session_id:
                meta = {"session_id": spec.session_id, "format_version": "1", **spec.metadata}
                w.add_metadata("demotape.session", meta)
            channels: dict[str, int] = {}
            for topic, msgtype, log_time, data in messages(spec):
                if topic not in channels:
                    schema = w.register_schema(msgtype, "ros2msg", ros2.schema_text(msgtype))
                    channels[topic] = w.register_channel(topic, "cdr", schema)
                w.add_message(channels[topic], log_time, data, log_time)
            w.finish()
        return path

    return _make


@pytest.fixture
def rosbag2_dir(tmp_path: Path) -> Callable[..., Path]:
    """Factory: writes a rosbag2 directory (rosbags' writer, mcap or sqlite3 storage) from a Spec."""
    counter = iter(range(1000))

    def _make(storage: str = "mcap", **kwargs: object) -> Path:
        spec = Spec(**kwargs)  # type: ignore[arg-type]
        path = tmp_path / f"bag{next(counter)}"
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with BagWriter(path, version=9, storage_plugin=plugin) as bag:
            conns = {}
            for topic, msgtype, log_time, data in messages(spec):
                if topic not in conns:
                    conns[topic] = bag.add_connection(topic, msgtype, typestore=ros2.typestore())
                bag.write(conns[topic], log_time, data)
        return path

    return _make
