"""`LoopConfig.frames_as_recorded`: the source sees each frame as the session records it (what a deployed policy
must see, since the trainer learns from the recorded JPEG), encoded once; a camera's own JPEG is left as sent."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from demotape.recorder import LoopConfig, run_session, topics
from demotape.recorder.ros2 import deserialize
from demotape.robot import Command, Observation, SimConfig, SimRobot, Workspace, load_workspace
from demotape.robot.jpeg import jpeg_decode, jpeg_encode


class Seeing:
    def __init__(self) -> None:
        self.seen: list[Observation] = []

    def act(self, obs: Observation) -> Command:
        self.seen.append(obs)
        return Command()


class CameraJpeg(SimRobot):
    """The sim, with a camera that sends its own JPEG (quality 40), as a real arm's may."""

    def observe(self) -> Observation:
        obs = super().observe()
        jpeg = jpeg_encode(obs.image, 40)
        return Observation(obs.stamp_ns, jpeg_decode(jpeg), obs.ee_pose, obs.joints, jpeg=jpeg)


def _run(robot_class: type[SimRobot], path: Path, as_recorded: bool) -> tuple[list[Observation], list[bytes]]:
    ws: Workspace = load_workspace(None)
    source = Seeing()
    with robot_class(SimConfig(camera_width=48, camera_height=48), start_ns=time.time_ns()) as sim:
        run_session(sim, source, ws, path, topics.DEPLOY_TOPICS, {}, LoopConfig(6, frames_as_recorded=as_recorded))
    with open(path, "rb") as f:
        stored = [
            bytes(deserialize(m.data, "sensor_msgs/msg/CompressedImage").data)
            for _, _, m in make_reader(f).iter_messages(topics=[topics.IMAGE.name])
        ]
    return source.seen, stored


def test_the_source_sees_exactly_the_recorded_frames(tmp_path: Path) -> None:
    seen, stored = _run(SimRobot, tmp_path / "a.mcap", as_recorded=True)
    assert len(seen) == len(stored) == 6
    for obs, jpeg in zip(seen, stored, strict=True):
        assert obs.jpeg == jpeg  # encoded once, in the loop; the writer records those bytes
        np.testing.assert_array_equal(obs.image, jpeg_decode(jpeg))
    raw, stored = _run(SimRobot, tmp_path / "b.mcap", as_recorded=False)  # the control: the raw render
    assert all(o.jpeg is None for o in raw)
    assert any(not np.array_equal(o.image, jpeg_decode(j)) for o, j in zip(raw, stored, strict=True))


def test_a_cameras_own_jpeg_is_shown_and_recorded_as_sent(tmp_path: Path) -> None:
    seen, stored = _run(CameraJpeg, tmp_path / "c.mcap", as_recorded=True)
    for obs, jpeg in zip(seen, stored, strict=True):
        assert obs.jpeg == jpeg
        np.testing.assert_array_equal(obs.image, jpeg_decode(jpeg))
    assert jpeg_encode(jpeg_decode(stored[0]), 90) != stored[0]  # not re-encoded at the recorder's quality
