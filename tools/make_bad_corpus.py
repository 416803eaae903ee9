"""Writes the static bad-input corpus under tests/data/bad/ (small, committed; see tests/test_bad_inputs.py).

Each file is malformed in one way. Inputs that must come from real components (a sim session, a shard,
a trained checkpoint) are built by the test's fixtures instead.

    python tools/make_bad_corpus.py [--out tests/data/bad]
"""

from __future__ import annotations

import argparse
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.writer import Writer

from demotape.recorder import ros2
from demotape.robot import Twist

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "bad"
START_NS = 1_000_000_000_000
PERIOD_NS = round(1e9 / 30)
FRAMES = 20
SIZE = 16
MAGIC = b"\x89MCAP0\r\n"
IMAGE, TWIST, BUTTON = "sensor_msgs/msg/CompressedImage", "geometry_msgs/msg/TwistStamped", "std_msgs/msg/Bool"


def _jpeg(k: int, size: int = SIZE) -> bytes:
    rgb = np.random.default_rng(k).integers(0, 255, (size, size, 3), dtype=np.uint8)
    return bytes(cv2.imencode(".jpg", rgb)[1].tobytes())


def _header(stamp: int, frame: str) -> Any:
    t = ros2.typestore().types
    sec, nsec = divmod(stamp, 1_000_000_000)
    return t["std_msgs/msg/Header"](t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame)


def _write(path: Path, messages: list[tuple[str, str, int, bytes]], session: bool = False) -> None:
    """An MCAP (python mcap writer, zstd chunks) of (topic, msgtype, log time, payload) in that order."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="demotape make_bad_corpus")
        if session:
            w.add_metadata("demotape.session", {"session_id": "b" * 32, "format_version": "1"})
        channels: dict[str, int] = {}
        for topic, msgtype, log_time, data in messages:
            if topic not in channels:
                schema = w.register_schema(msgtype, "ros2msg", ros2.schema_text(msgtype))
                channels[topic] = w.register_channel(topic, "cdr", schema)
            w.add_message(channels[topic], log_time, data, log_time)
        w.finish()


def _frames(
    image: Callable[[int], bytes] = _jpeg,
    twist: Callable[[int], Twist] = lambda k: Twist(0.01 * k, 0.0, 0.0, 0.0, 0.0, 0.1),
    stamp: Callable[[int], int] = lambda k: START_NS + k * PERIOD_NS,
    topics: tuple[str, str] = ("/cam/image", "/cmd_vel"),
) -> list[tuple[str, str, int, bytes]]:
    """FRAMES camera frames, each with the twist stamped like it; image and twist bytes overridable per frame."""
    t = ros2.typestore().types
    out = []
    for k in range(FRAMES):
        s = stamp(k)
        msg = t[IMAGE](_header(s, "cam"), "jpeg", np.frombuffer(image(k), np.uint8))
        out.append((topics[0], IMAGE, START_NS + k * PERIOD_NS, ros2.serialize(msg, IMAGE)))
        out.append((topics[1], TWIST, START_NS + k * PERIOD_NS, ros2.twist_stamped(s, "tool0", twist(k))))
    return out


def _session_frames(image: Callable[[int], bytes] = _jpeg) -> list[tuple[str, str, int, bytes]]:
    """A demotape-like session: the session topics, the record button on from the first frame."""
    out = _frames(image=image, topics=("/camera/image/compressed", "/teleop/twist"))
    return [("/teleop/recording", BUTTON, START_NS, ros2.bool_msg(True)), *out]


def nan_inf_twists() -> list[tuple[str, str, int, bytes]]:
    """Frame 3's twist is NaN, frame 7's +inf, frame 11's angular -inf: 3 frames dropped."""
    bad = {3: Twist(float("nan")), 7: Twist(float("inf")), 11: Twist(0, 0, 0, 0, 0, float("-inf"))}
    return _frames(twist=lambda k: bad.get(k, Twist(0.01 * k)))


def non_monotonic() -> list[tuple[str, str, int, bytes]]:
    """Frames 5 and 6 swap stamps (out of order); frame 12 repeats frame 11's stamp (1 duplicate dropped)."""
    order = {5: 6, 6: 5, 12: 11}
    return _frames(stamp=lambda k: START_NS + order.get(k, k) * PERIOD_NS)


def not_jpeg() -> list[tuple[str, str, int, bytes]]:
    """A session whose frames 2, 9 and 15 say "jpeg" but hold PNG bytes, noise and half a JPEG."""
    png = bytes(cv2.imencode(".png", np.zeros((SIZE, SIZE, 3), np.uint8))[1].tobytes())
    noise = bytes(np.random.default_rng(9).integers(0, 255, 600, dtype=np.uint8))
    bad = {2: png, 9: noise, 15: _jpeg(15)[:300]}
    return _session_frames(image=lambda k: bad.get(k, _jpeg(k)))


def raw_bad_size() -> list[tuple[str, str, int, bytes]]:
    """Raw rgb8 images of 16x16; frame 4 holds too few bytes, frame 8 is 0x0, frame 12's step is too short."""
    t = ros2.typestore().types
    out = []
    for k in range(FRAMES):
        s = START_NS + k * PERIOD_NS
        width, height, step, n = SIZE, SIZE, 3 * SIZE, 3 * SIZE * SIZE
        if k == 4:
            n = 100
        elif k == 8:
            width = height = step = n = 0
        elif k == 12:
            step = SIZE
            n = step * height
        data = np.random.default_rng(k).integers(0, 255, n, dtype=np.uint8)
        msg = t["sensor_msgs/msg/Image"](_header(s, "cam"), height, width, "rgb8", 0, step, data)
        out.append(("/cam/image", "sensor_msgs/msg/Image", s, ros2.serialize(msg, "sensor_msgs/msg/Image")))
        out.append(("/cmd_vel", TWIST, s, ros2.twist_stamped(s, "tool0", Twist(0.01 * k))))
    return out


def corrupt_cdr() -> list[tuple[str, str, int, bytes]]:
    """Frame 6's image message and frame 10's twist message are cut short (not decodable CDR)."""
    out = _frames()
    for k, cut in ((12, 10), (21, 9)):  # message 12 is frame 6's image, 21 frame 10's twist
        topic, msgtype, t, data = out[k]
        out[k] = (topic, msgtype, t, data[:cut])
    return out


def wrong_schema() -> list[tuple[str, str, int, bytes]]:
    """The session's topic names, but the camera and teleop topics carry std_msgs/msg/String."""
    t = ros2.typestore().types
    text = ros2.serialize(t["std_msgs/msg/String"](data="not an image"), "std_msgs/msg/String")
    out = [("/teleop/recording", BUTTON, START_NS, ros2.bool_msg(True))]
    for k in range(5):
        s = START_NS + k * PERIOD_NS
        out += [
            ("/camera/image/compressed", "std_msgs/msg/String", s, text),
            ("/teleop/twist", "std_msgs/msg/String", s, text),
        ]
    return out


def wrong_topics() -> list[tuple[str, str, int, bytes]]:
    """A valid ROS 2 file without a single image or twist topic."""
    t = ros2.typestore().types
    msg = ros2.serialize(t["std_msgs/msg/String"](data="hello"), "std_msgs/msg/String")
    return [("/chatter", "std_msgs/msg/String", START_NS + k * PERIOD_NS, msg) for k in range(5)]


def build(out: Path) -> list[Path]:
    """Writes every corpus file into `out`; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    for name, make in (
        ("nan_inf_twists.mcap", nan_inf_twists),
        ("non_monotonic.mcap", non_monotonic),
        ("raw_bad_size.mcap", raw_bad_size),
        ("corrupt_cdr.mcap", corrupt_cdr),
        ("wrong_topics.mcap", wrong_topics),
    ):
        _write(out / name, make())
    _write(out / "not_jpeg.mcap", not_jpeg(), session=True)
    _write(out / "wrong_schema.mcap", wrong_schema(), session=True)
    valid = (out / "wrong_topics.mcap").read_bytes()
    (out / "empty.mcap").write_bytes(b"")
    (out / "garbage.mcap").write_bytes(bytes(np.random.default_rng(0).integers(0, 255, 512, dtype=np.uint8)))
    (out / "wrong_magic.mcap").write_bytes(b"\x89PNG\r\n\x1a\n" + valid[len(MAGIC) :])
    (out / "magic_only.mcap").write_bytes(MAGIC)
    (out / "truncated_header.mcap").write_bytes(valid[:20])
    # A record claiming 2^63 bytes: a reader must not try to allocate or read them.
    (out / "huge_record_length.mcap").write_bytes(MAGIC + struct.pack("<BQ", 0x01, 1 << 63) + b"\x00" * 16)
    (out / "not_a_checkpoint.pt").write_bytes(bytes(np.random.default_rng(1).integers(0, 255, 1024, dtype=np.uint8)))
    (out / "bad_poses.toml").write_text("[[pose]]\nname = 'flat'\noffset = [0.1, 0.2]\n")
    bag = out / "bad_bag"
    bag.mkdir(exist_ok=True)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [9\n")
    return sorted(p for p in out.rglob("*") if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=OUT, help="corpus directory (default: tests/data/bad)")
    args = parser.parse_args()
    paths = build(args.out)
    total = sum(p.stat().st_size for p in paths)
    for p in paths:
        print(f"{p.stat().st_size:8d}  {p.relative_to(args.out)}")
    print(f"{total:8d}  total ({len(paths)} files)")


if __name__ == "__main__":
    main()
