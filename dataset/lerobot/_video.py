"""The camera as LeRobot's video files, through PyAV (its wheels ship FFmpeg with SVT-AV1 and x264).

Writing: one mp4 per video file, the episodes back to back, frame n at pts n in a 1/fps time base, LeRobot's
encoder settings (yuv420p, a keyframe every 2 frames, `faststart`), and a keyframe at each episode's first
frame, as LeRobot's files have (it encodes episodes apart and concatenates them): a reader can then cut an
episode out without decoding the one before (Rerun does). Reading: every frame of a file in order, each with
its time [s].
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import DatasetError

PIX_FMT = "yuv420p"
GOP = 2  # LeRobot's keyframe interval: random access decodes at most one frame more
SVTAV1_PRESET = 12  # LeRobot's default SVT-AV1 preset (its fastest)


def av_module() -> Any:
    """PyAV, imported on first use (a demotape dependency; the error says how to get it)."""
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its whole configuration at its default level
    try:
        import av
    except ImportError:
        raise DatasetError("LeRobot videos need PyAV: pip install 'av>=14' (a demotape dependency)") from None
    return av


def _scheduling() -> tuple[int, Any] | None:
    """This thread's scheduling policy and priority (None where the OS has no such call)."""
    if not hasattr(os, "sched_getscheduler"):
        return None
    return os.sched_getscheduler(0), os.sched_getparam(0)


def _restore(saved: tuple[int, Any] | None) -> None:
    """Puts this thread back on `saved`'s policy. SVT-AV1, run as root, moves the thread that opens it to
    SCHED_FIFO 99; left there, every process started afterwards (a Ray worker, a test's subprocess) inherits
    real-time priority and busy threads starve the machine (the suite hung on it)."""
    if saved is not None and (os.sched_getscheduler(0), os.sched_getparam(0)) != saved:
        os.sched_setscheduler(0, saved[0], saved[1])


def codec_options(vcodec: str, crf: int) -> dict[str, str]:
    """The encoder options LeRobot 0.7 passes for this codec."""
    options = {"g": str(GOP), "crf": str(crf)}
    if vcodec == "libsvtav1":
        options.update(preset=str(SVTAV1_PRESET), **{"svtav1-params": "fast-decode=0"})
    else:
        options["forced-idr"] = "1"  # x264: a forced keyframe is an IDR frame, where a reader can start
    return options


class VideoWriter:
    """Encodes BGR frames of one size into one mp4; `frames` counts them (the next frame's pts).

    Args:
        path: the .mp4 to write.
        fps: frame rate [Hz].
        width, height: frame size [px] (even: yuv420p halves the chroma planes).
        vcodec: an FFmpeg encoder name (libsvtav1, h264).
        crf: the encoder's quality setting.
    """

    def __init__(self, path: Path, fps: int, width: int, height: int, vcodec: str, crf: int) -> None:
        av = av_module()
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.frames = 0
        self._av = av
        self._sched = _scheduling()
        self._container = av.open(str(path), "w", options={"movflags": "faststart"})
        self._stream = self._container.add_stream(vcodec, rate=fps, options=codec_options(vcodec, crf))
        self._stream.pix_fmt = PIX_FMT
        self._stream.width, self._stream.height = width, height

    def add(self, bgr: npt.NDArray[np.uint8], keyframe: bool = False) -> None:
        """Encodes one frame (H x W x 3 uint8, BGR), as a keyframe if asked."""
        frame = self._av.VideoFrame.from_ndarray(bgr, format="bgr24")
        frame.pts = self.frames
        if keyframe:
            frame.pict_type = self._av.video.frame.PictureType.I
        self._container.mux(self._stream.encode(frame))
        _restore(self._sched)  # the encoder starts on the first frame
        self.frames += 1

    def bytes_written(self) -> int:
        """The file's size so far [bytes] (the encoder holds a few frames back)."""
        return self.path.stat().st_size if self.path.exists() else 0

    def close(self) -> dict[str, Any]:
        """Flushes and closes the file; returns the stream's `video.*` info as LeRobot records it."""
        self._container.mux(self._stream.encode(None))
        self._container.close()
        _restore(self._sched)
        return {"codec": self._stream.codec_context.codec.canonical_name, "pix_fmt": PIX_FMT}


def decode(path: Path) -> Iterator[tuple[float, npt.NDArray[np.uint8]]]:
    """(time [s], BGR frame) of every frame of a video file, in decoding order.

    Raises:
        DatasetError: the file cannot be opened or decoded (truncated, not a video).
    """
    av = av_module()
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            for frame in container.decode(stream):
                if frame.pts is not None:
                    yield float(frame.pts * stream.time_base), frame.to_ndarray(format="bgr24")
    except (av.FFmpegError, IndexError) as err:
        raise DatasetError(f"cannot decode video {path}: {err}: truncated or not a video?") from None
