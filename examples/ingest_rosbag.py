"""Slice a ROS 2 bag recorded on a real robot (here: one written with rosbags, as rosbag2 would).

    python examples/ingest_rosbag.py OUT_DIR

Writes a tiny rosbag2 directory (raw rgb8 camera + geometry_msgs/Twist commands, no ROS install needed),
then slices it: without a record button every frame is a demo frame, raw images are JPEG-encoded once, and
the image and twist topics are found by type.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from demotape.dataset import Shard, SliceConfig, slice_sessions


def write_bag(path: Path, frames: int = 60) -> Path:
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
        cam = bag.add_connection("/camera/color/image_raw", "sensor_msgs/msg/Image", typestore=store)
        cmd = bag.add_connection("/servo/cmd_vel", "geometry_msgs/msg/Twist", typestore=store)
        for k in range(frames):
            stamp = 1_700_000_000_000_000_000 + k * 33_333_333
            sec, nsec = divmod(stamp, 1_000_000_000)
            header = t["std_msgs/msg/Header"](t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), "camera")
            pixels = np.full((48, 64, 3), (k * 4) % 255, np.uint8).reshape(-1)
            image = t["sensor_msgs/msg/Image"](header, 48, 64, "rgb8", 0, 64 * 3, pixels)
            bag.write(cam, stamp, store.serialize_cdr(image, "sensor_msgs/msg/Image"))
            vec = t["geometry_msgs/msg/Vector3"]
            twist = t["geometry_msgs/msg/Twist"](vec(0.01 * k, 0.0, 0.0), vec(0.0, 0.0, 0.0))
            bag.write(cmd, stamp, store.serialize_cdr(twist, "geometry_msgs/msg/Twist"))
    return path


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "bag-example")
    bag = write_bag(out / "bag")
    (shard,) = slice_sessions(SliceConfig((bag,), out / "shards", (1.0,), name="bag"))
    source = Shard(shard.path).meta.sources[0]
    print(
        f"{shard.name}: {shard.images} images from {source['topics']['image']} paired with {source['topics']['twist']}"
    )


if __name__ == "__main__":
    main()
