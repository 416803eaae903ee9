"""What `check` keeps of each camera frame: a hash of its bytes and a small grey thumbnail (for frozen frames)."""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import numpy.typing as npt

from demotape.recorder.config import CheckConfig


def frame_hash(data: bytes) -> int:
    """A 64-bit hash of a frame's bytes."""
    return int.from_bytes(hashlib.blake2b(data, digest_size=8).digest(), "little")


def pixel_hash(data: bytes) -> int:
    """A 64-bit hash of a JPEG's decoded pixels (of its bytes where it does not decode)."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    return frame_hash(data if image is None else np.ascontiguousarray(image).tobytes())


def _thumb(data: bytes) -> npt.NDArray[np.uint8] | None:
    # JPEG decodes at 1/8 scale from the DC coefficients alone: a tenth of a full decode's cost.
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8)
    return None if image is None else np.asarray(image, dtype=np.uint8)


def thumbnails(images: list[bytes], config: CheckConfig) -> npt.NDArray[np.uint8] | None:
    """N x h x w grey thumbnails at 1/8 scale (a frame that does not decode: black); None when `frozen_diff` is 0."""
    if config.frozen_diff <= 0 or not images:
        return None
    out = [_thumb(b) for b in images]
    shape = next((x.shape for x in out if x is not None), None)
    if shape is None:
        return None
    blank = np.zeros(shape, np.uint8)
    return np.stack([x if x is not None and x.shape == shape else blank for x in out]).astype(np.uint8)
