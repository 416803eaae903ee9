"""The JPEG codec of camera frames (RGB in and out): what the recorder writes, the deploy loop shows the policy
and the sim's camera pipeline round-trips, in one place."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from .errors import RobotError


def jpeg_encode(rgb: npt.NDArray[np.uint8], quality: int) -> bytes:
    """An HxWx3 uint8 RGB image as JPEG bytes at `quality` (1-100): what the recorder writes for a frame."""
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RobotError("JPEG encoding failed")
    return jpeg.tobytes()


def jpeg_decode(jpeg: bytes) -> npt.NDArray[np.uint8]:
    """JPEG bytes as an HxWx3 uint8 RGB image."""
    bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise RobotError("not a decodable JPEG")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def jpeg_roundtrip(rgb: npt.NDArray[np.uint8], quality: int) -> npt.NDArray[np.uint8]:
    """An HxWx3 uint8 RGB image as it reads back after JPEG encoding at `quality` (1-100)."""
    return jpeg_decode(jpeg_encode(rgb, quality))
