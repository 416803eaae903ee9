"""OpenCVCamera on video files written with cv2.VideoWriter (MJPG in an .avi, MPEG-4 in an .mp4): every frame
arrives with a monotonic capture time, MJPG frames pass through byte for byte, settings are checked."""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from demotape.robot import CameraConfig, Frame, OpenCVCamera, RobotError

from .conftest import FPS, H, W


def avi_frames(path: Path) -> list[bytes]:
    """The '00dc' video chunks of an AVI, by walking its RIFF structure (an oracle independent of OpenCV)."""
    data = path.read_bytes()
    assert data[:4] == b"RIFF" and data[8:12] == b"AVI "
    out: list[bytes] = []

    def walk(start: int, end: int) -> None:
        pos = start
        while pos + 8 <= end:
            tag, size = data[pos : pos + 4], struct.unpack("<I", data[pos + 4 : pos + 8])[0]
            if tag == b"LIST":
                walk(pos + 12, pos + 8 + size)
            elif tag == b"00dc":
                out.append(data[pos + 8 : pos + 8 + size])
            pos += 8 + size + (size & 1)

    walk(12, len(data))
    return out


def read_to_end(camera: OpenCVCamera) -> list[Frame]:
    """Every frame the test thread sees until the source ends (the newest each time: on a loaded machine a
    frame may be overtaken by the next before it is read, which `seq` shows)."""
    frames: list[Frame] = []
    while True:
        frame = camera.read(1.0, after_seq=frames[-1].seq if frames else -1)
        if frame is None or (frames and frame.seq == frames[-1].seq):
            return frames
        frames.append(frame)


@pytest.mark.parametrize(("suffix", "fourcc"), [(".avi", "MJPG"), (".mp4", "mp4v")])
def test_every_frame_arrives_in_order_with_monotonic_capture_times(
    video: Callable[..., Path], suffix: str, fourcc: str
) -> None:
    path = video(30, suffix, fourcc)
    with OpenCVCamera(CameraConfig(str(path), W, H, FPS)) as camera:
        frames = read_to_end(camera)
        assert camera.ended
    seqs = np.array([f.seq for f in frames])
    assert seqs[-1] == 29 and len(frames) >= 10  # all 30 frames came from the file; most were seen here
    assert np.all(np.diff(seqs) > 0)
    stamps = np.array([f.stamp_ns for f in frames])
    assert np.all(np.diff(stamps) > 0)
    # A file plays at its own rate, as a live camera would deliver it: on average over the file (a loaded
    # host delays single frames and the reader catches up, so frame-to-frame gaps are not the contract).
    rate = (stamps[-1] - stamps[0]) / (seqs[-1] - seqs[0]) / 1e9
    assert 0.8 / FPS < rate < 1.25 / FPS
    assert all(f.image.shape == (H, W, 3) and f.image.dtype == np.uint8 for f in frames)
    assert (frames[0].jpeg is not None) == (fourcc == "MJPG")


def test_mjpg_frames_pass_through_byte_for_byte(video: Callable[..., Path]) -> None:
    path = video(30, ".avi", "MJPG")
    chunks = avi_frames(path)
    assert len(chunks) == 30
    with OpenCVCamera(CameraConfig(str(path), W, H, FPS)) as camera:
        assert camera.settings()["jpeg_passthrough"] is True
        frames = read_to_end(camera)
    assert frames[-1].seq == 29 and [f.jpeg for f in frames] == [chunks[f.seq] for f in frames]
    bgr = cv2.imdecode(np.frombuffer(chunks[29], np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(frames[-1].image, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def test_passthrough_off_decodes_and_keeps_no_bytes(video: Callable[..., Path]) -> None:
    with OpenCVCamera(CameraConfig(str(video(30)), W, H, FPS, jpeg_passthrough=False)) as camera:
        frame = camera.read(1.0)
        assert frame is not None and frame.jpeg is None and frame.image.shape == (H, W, 3)


@pytest.mark.parametrize(
    ("change", "key"),
    [({"width": 640}, "camera.width"), ({"height": 40}, "camera.width"), ({"fps": 15.0}, "camera.fps")],
)
def test_a_setting_the_source_does_not_give_is_an_error(
    video: Callable[..., Path], change: dict[str, object], key: str
) -> None:
    values = {"width": W, "height": H, "fps": FPS, **change}
    with pytest.raises(RobotError, match=key):
        OpenCVCamera(CameraConfig(str(video(30)), **values))  # type: ignore[arg-type]


def test_a_missing_source_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(RobotError, match="neither a /dev/video device, a file nor a URL"):
        OpenCVCamera(CameraConfig(str(tmp_path / "nope.avi")))
    with pytest.raises(RobotError, match="fourcc"):
        CameraConfig("/dev/video0", fourcc="MJPEG")
