"""A wrist camera through OpenCV: a V4L2 device, or any OpenCV source (a video file, a stream URL).

A reader thread keeps only the newest frame with its capture time (the wall clock, UNIX epoch [ns], taken
when the frame arrives), so the control loop never works through a backlog. A stalled camera simply stops
producing new frames: the loop's stale-frame rule (`LoopConfig.max_image_age_s`) then stops the arm.

Where the camera already sends JPEG (a V4L2 camera in MJPG mode, an MJPG video file), the frame's own bytes
are kept beside the decoded image and recorded as they are, without a decode and re-encode.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from ..errors import RobotError

_SOI = b"\xff\xd8"  # a JPEG starts with the start-of-image marker


@dataclass(frozen=True)
class CameraConfig:
    """How the wrist camera is opened.

    Attributes:
        source: "/dev/videoN" or a device index ("0") for a V4L2 camera; otherwise any OpenCV source (a video
            file, a stream URL). A video file plays at its own frame rate, as a live camera would.
        width: image width [px]; set on a device and checked after setting, checked against a file.
        height: image height [px].
        fps: frame rate [Hz]; the control loop runs at this rate.
        fourcc: pixel format of a device: "auto" (MJPG where the camera offers it, else the camera's own) or
            four characters ("MJPG", "YUYV") that the camera must accept.
        jpeg_passthrough: record the camera's own JPEG bytes where it sends JPEG (no re-encoding).
        fovy_deg: the lens' vertical field of view [deg], for the session metadata (None: not measured).
    """

    source: str
    width: int = 640
    height: int = 480
    fps: float = 30.0
    fourcc: str = "auto"
    jpeg_passthrough: bool = True
    fovy_deg: float | None = None

    def __post_init__(self) -> None:
        if not self.source:
            raise RobotError("CameraConfig.source must name a device (/dev/video0) or a video file")
        for name in ("width", "height"):
            if not 16 <= getattr(self, name) <= 8192:
                raise RobotError(f"CameraConfig.{name} must be in [16, 8192] px, got {getattr(self, name)}")
        if not (1.0 <= self.fps <= 240.0):
            raise RobotError(f"CameraConfig.fps must be in [1, 240] Hz, got {self.fps}")
        if self.fourcc != "auto" and len(self.fourcc) != 4:
            raise RobotError(f"CameraConfig.fourcc must be 'auto' or four characters like 'MJPG', got {self.fourcc!r}")

    @property
    def is_device(self) -> bool:
        """True for a V4L2 device (a /dev/video path or a bare index)."""
        return self.source.isdigit() or self.source.startswith("/dev/video")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        return asdict(self)


class Frame(NamedTuple):
    """One camera frame.

    Attributes:
        seq: frames delivered before this one (0 for the first).
        stamp_ns: capture time, wall clock (UNIX epoch) [ns].
        image: HxWx3 uint8 RGB.
        jpeg: the camera's own JPEG bytes of `image` (None where the camera does not send JPEG).
    """

    seq: int
    stamp_ns: int
    image: npt.NDArray[np.uint8]
    jpeg: bytes | None


def _fourcc_code(text: str) -> int:
    """cv2.VideoWriter_fourcc: four characters packed little-endian."""
    return sum(ord(ch) << (8 * i) for i, ch in enumerate(text))


def _fourcc_text(value: float) -> str:
    code = int(value)
    return "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4)) if code > 0 else ""


class OpenCVCamera:
    """A camera read on its own thread; `read` returns the newest frame.

    Raises:
        RobotError: the source cannot be opened, ignores a setting, or gives no first frame within 5 s.
    """

    def __init__(self, config: CameraConfig, first_frame_timeout_s: float = 5.0) -> None:
        self.config = config
        self._is_file = not config.is_device and Path(config.source).is_file()
        self._cap = self._open()
        self._passthrough = False
        try:
            self._settings = self._configure()
        except BaseException:
            self._cap.release()
            raise
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._stop = threading.Event()
        self.ended = False  # the source gave its last frame (a file at its end, a device that failed)
        self.read_failures = 0
        self._thread = threading.Thread(target=self._run, name="demotape-camera", daemon=True)
        self._thread.start()
        if self.read(first_frame_timeout_s) is None:
            self.close()
            hint = "; its frames are not JPEG: set camera.jpeg_passthrough = false" if self.read_failures else ""
            raise RobotError(f"camera {config.source} gave no frame within {first_frame_timeout_s:g} s{hint}")

    # -- opening and settings ---------------------------------------------------------------------------

    def _open(self) -> cv2.VideoCapture:
        src = self.config.source
        if self.config.is_device:
            cap = cv2.VideoCapture(int(src) if src.isdigit() else src, cv2.CAP_V4L2)
        else:
            if not self._is_file and "://" not in src:
                raise RobotError(f"camera source {src} is neither a /dev/video device, a file nor a URL")
            cap = cv2.VideoCapture(src)
        if not cap.isOpened():
            raise RobotError(f"cannot open camera {src} (is it connected, and readable by this user?)")
        return cap

    def _configure(self) -> dict[str, Any]:
        """Sets (device) or checks (file) every setting, and reads back what the source really gives."""
        c, cap = self.config, self._cap
        if not self._is_file:
            self._set_device()
        got_w, got_h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        got_fps = float(cap.get(cv2.CAP_PROP_FPS))
        where = f"camera {c.source}"
        if (got_w, got_h) != (c.width, c.height):
            raise RobotError(
                f"{where} gives {got_w}x{got_h} px, not the configured camera.width x height {c.width}x{c.height}"
            )
        # A stream may not report its rate (0); anything else must match.
        if got_fps > 0 and not math.isclose(got_fps, c.fps, abs_tol=0.5):
            raise RobotError(f"{where} runs at {got_fps:g} fps, not the configured camera.fps {c.fps:g}")
        fourcc = _fourcc_text(cap.get(cv2.CAP_PROP_FOURCC))
        if c.jpeg_passthrough and fourcc == "MJPG":
            self._passthrough = self._enable_passthrough()
        return {
            "source": c.source,
            "kind": "device" if c.is_device else ("file" if self._is_file else "stream"),
            "backend": cap.getBackendName(),
            "width": got_w,
            "height": got_h,
            "fps": got_fps if got_fps > 0 else c.fps,
            "fourcc": fourcc,
            "jpeg_passthrough": self._passthrough,
            "fovy_deg": c.fovy_deg,
        }

    def _set_device(self) -> None:
        c, cap = self.config, self._cap
        where = f"camera {c.source}"
        # V4L2 takes the pixel format first: the sizes and rates on offer depend on it.
        want = "MJPG" if c.fourcc == "auto" else c.fourcc
        cap.set(cv2.CAP_PROP_FOURCC, _fourcc_code(want))
        got = _fourcc_text(cap.get(cv2.CAP_PROP_FOURCC))
        if got != want and c.fourcc != "auto":
            raise RobotError(f"{where} ignored camera.fourcc = {want!r} (it gives {got!r}); set fourcc = 'auto'")
        for prop, value, key in (
            (cv2.CAP_PROP_FRAME_WIDTH, c.width, "width"),
            (cv2.CAP_PROP_FRAME_HEIGHT, c.height, "height"),
            (cv2.CAP_PROP_FPS, c.fps, "fps"),
        ):
            cap.set(prop, value)
            got_value = cap.get(prop)
            if not math.isclose(got_value, value, abs_tol=0.5):
                raise RobotError(f"{where} ignored camera.{key} = {value:g} (it gives {got_value:g})")

    def _enable_passthrough(self) -> bool:
        """Asks for the encoded frames themselves (V4L2 and FFmpeg: CAP_PROP_FORMAT = -1); False if refused."""
        cap = self._cap
        if self.config.is_device:
            cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        return bool(cap.set(cv2.CAP_PROP_FORMAT, -1)) and cap.get(cv2.CAP_PROP_FORMAT) == -1

    # -- reading --------------------------------------------------------------------------------------

    def _decode(self, raw: np.ndarray) -> tuple[npt.NDArray[np.uint8], bytes | None] | None:
        if self._passthrough:
            data = raw.tobytes()
            if not data.startswith(_SOI):
                return None
            bgr = cv2.imdecode(raw.reshape(-1), cv2.IMREAD_COLOR)
            if bgr is None:
                return None
            return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8), data
        return np.asarray(cv2.cvtColor(raw, cv2.COLOR_BGR2RGB), dtype=np.uint8), None

    def _run(self) -> None:
        period = 1.0 / self.config.fps
        next_due = time.monotonic()
        seq = 0
        while not self._stop.is_set():
            if self._is_file:  # a file has no clock of its own: play it at its rate
                self._stop.wait(max(0.0, next_due - time.monotonic()))
                next_due += period
            ok, raw = self._cap.read()
            stamp = time.time_ns()
            if not ok:
                if self._is_file or self._stop.is_set():
                    break
                self.read_failures += 1  # a device hiccup: no new frame; the loop's stale rule acts on it
                self._stop.wait(period)
                continue
            decoded = self._decode(raw)
            if decoded is None:
                self.read_failures += 1
                continue
            with self._cond:
                self._latest = Frame(seq, stamp, *decoded)
                self._cond.notify_all()
            seq += 1
        self.ended = True

    def read(self, timeout_s: float, after_seq: int = -1) -> Frame | None:
        """The newest frame with `seq > after_seq`, waiting up to `timeout_s` [s] for one.

        Returns:
            That frame; if none arrives in time, the newest frame there is (older), or None before the first.
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._latest is None or self._latest.seq <= after_seq:
                left = deadline - time.monotonic()
                if left <= 0:  # an ended source waits too: the loop keeps the camera's pace
                    break
                self._cond.wait(left)
            return self._latest

    def settings(self) -> dict[str, Any]:
        """What the camera really runs at (read back after setting): source, size, fps, fourcc, pass-through."""
        return dict(self._settings)

    def close(self) -> None:
        """Stops the reader thread and releases the device (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._cap.release()

    def __enter__(self) -> OpenCVCamera:
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self.close()
