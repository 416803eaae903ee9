"""A learnable toy shard: a bright square whose horizontal position is the twist's vx (and -vy); with a gripper,
the gripper command closed where the background is light."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.writer import Writer

from demotape.dataset import SliceConfig, slice_sessions
from demotape.recorder import ros2
from demotape.robot import Twist
from tests._tasks import session_keys, yaw_task

PERIOD = round(1e9 / 30)


def write_toy_session(
    path: Path,
    frames: int = 240,
    size: int = 64,
    seed: int = 0,
    metadata: dict[str, str] | None = None,
    gripper: bool = False,
) -> Path:
    """A demotape-like session: demos of 30 frames with 6-frame pauses; vx = square position - 0.5 (`metadata`:
    more `demotape.session` keys, e.g. a task's). With `gripper`, each frame's background is light or dark (drawn
    after the square, so the draws without it are today's) and /gripper/command says closed (1) where it is light,
    open (0) where dark."""
    rng = np.random.default_rng(seed)
    t = ros2.typestore().types
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="toy")
        w.add_metadata("demotape.session", {"session_id": f"{seed:032d}", "format_version": "1", **(metadata or {})})
        ids = {}
        for topic, msgtype in (
            ("/camera/image/compressed", "sensor_msgs/msg/CompressedImage"),
            ("/teleop/twist", "geometry_msgs/msg/TwistStamped"),
            ("/teleop/recording", "std_msgs/msg/Bool"),
            *((("/gripper/command", "std_msgs/msg/Float64"),) if gripper else ()),
        ):
            schema = w.register_schema(msgtype, "ros2msg", ros2.schema_text(msgtype))
            ids[topic] = w.register_channel(topic, "cdr", schema)
        for k in range(frames):
            s = 1_000_000_000_000 + k * PERIOD
            p = float(rng.uniform())
            closed = gripper and bool(rng.uniform() < 0.5)
            image = np.full((size, size, 3), 150 if closed else 60, np.uint8)
            col = int(p * (size - 12))
            image[size // 2 - 6 : size // 2 + 6, col : col + 12] = 255
            jpeg = cv2.imencode(".jpg", image)[1].tobytes()
            if gripper:
                w.add_message(ids["/gripper/command"], s, ros2.float64_msg(float(closed)), s)
            w.add_message(ids["/camera/image/compressed"], s, ros2.compressed_image(s, "cam", jpeg), s)
            w.add_message(ids["/teleop/twist"], s, ros2.twist_stamped(s, "tool0", Twist(p - 0.5, 0.5 - p)), s)
            if k % 36 in (0, 30):
                w.add_message(ids["/teleop/recording"], s, ros2.bool_msg(k % 36 == 0), s)
        del t
        w.finish()
    return path


@pytest.fixture(scope="session")
def toy_shard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 64-px shard of about 200 frames, 7 demos, 2 of them held out."""
    tmp = tmp_path_factory.mktemp("toy")
    session = write_toy_session(tmp / "toy.mcap")
    (summary,) = slice_sessions(SliceConfig((session,), tmp, (1.0,), name="toy", val_fraction=0.25))
    return summary.path


@pytest.fixture(scope="session")
def yaw_shard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The toy shard, recorded as a task whose goal fixes the yaw about the optical axis."""
    tmp = tmp_path_factory.mktemp("toy-yaw")
    session = write_toy_session(tmp / "toy.mcap", frames=120, metadata=session_keys(yaw_task()))
    (summary,) = slice_sessions(SliceConfig((session,), tmp, (1.0,), name="yaw", val_fraction=0.25))
    return summary.path


@pytest.fixture(scope="session")
def grip_shard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The toy shard of a session with a gripper: its `gripper` column closed (1) on a light background."""
    tmp = tmp_path_factory.mktemp("toy-grip")
    session = write_toy_session(tmp / "toy.mcap", gripper=True)
    (summary,) = slice_sessions(SliceConfig((session,), tmp, (1.0,), name="grip", val_fraction=0.25))
    return summary.path


@pytest.fixture(scope="session")
def chunk_shard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 64-px shard with a second camera (`scene`), the wrench and a gripper: 6 demos of 30 frames, 2 held out
    (`tests/trainer/_chunk_shard.py` says what is learnable from what)."""
    from tests.trainer._chunk_shard import write_chunk_session

    tmp = tmp_path_factory.mktemp("toy-chunk")
    session = write_chunk_session(tmp / "chunk.mcap")
    (summary,) = slice_sessions(
        SliceConfig((session,), tmp, (1.0,), name="chunk", val_fraction=0.25), warn=lambda line: None
    )
    return summary.path
