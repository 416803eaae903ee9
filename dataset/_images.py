"""A chosen image topic of a slice input decoded to whole JPEG bytes, one message at a time, onto the spill.

Every image becomes JPEG bytes (a CompressedImage's own bytes, untouched, where they are a whole JPEG; a raw
Image encoded at `RAW_JPEG_QUALITY`) or None for a bad one (counted by the caller as `bad_image`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from demotape.recorder import topics as session_topics
from demotape.recorder.read import RawMessage, decode_messages

from ._collect import COMPRESSED_IMAGE, RAW_IMAGE, Raw
from ._spill import JpegColumn
from .errors import DatasetError

I64 = npt.NDArray[np.int64]
_RAW_ENCODINGS = {"rgb8": cv2.COLOR_RGB2BGR, "bgr8": None, "mono8": None}
RAW_JPEG_QUALITY = 95


def jpeg_of(msg: Any) -> bytes | None:
    """JPEG bytes of an image message (CompressedImage or Image), copied untouched when already JPEG; None if
    unusable."""
    if getattr(type(msg), "__msgtype__", COMPRESSED_IMAGE) == COMPRESSED_IMAGE:
        data = msg.data.tobytes()
        if "jpeg" in msg.format.lower() or "jpg" in msg.format.lower():
            # A whole JPEG starts with SOI and ends with EOI; a truncated one lacks the end.
            return data if data[:2] == b"\xff\xd8" and data.rstrip(b"\x00")[-2:] == b"\xff\xd9" else None
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    else:
        if msg.encoding not in _RAW_ENCODINGS:
            raise DatasetError(
                f"raw image encoding {msg.encoding!r} unsupported; supported: {', '.join(_RAW_ENCODINGS)}"
            )
        channels = 1 if msg.encoding == "mono8" else 3
        if not (
            msg.width and msg.height and msg.step >= msg.width * channels and len(msg.data) == msg.height * msg.step
        ):
            return None  # the pixels do not fill the size the header claims
        rows = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.step)
        image = rows[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
        code = _RAW_ENCODINGS[msg.encoding]
        image = cv2.cvtColor(image, code) if code is not None else image
    if image is None:
        return None
    ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, RAW_JPEG_QUALITY])
    return jpeg.tobytes() if ok else None


# The registry's image entry, renamed for the topic picked: an image topic may also hold raw images.
IMAGE = session_topics.IMAGE._replace(accepts=(RAW_IMAGE,), decode=jpeg_of)


class ImageRead(NamedTuple):
    """A topic's images in stamp order (ties in file order) and what reading them found.

    Attributes:
        stamps: header stamps [ns] (the log time of a message that did not decode).
        images: per stamp, the JPEG bytes or None (on the spill).
        file_stamps: the stamps in file order.
        corrupt: messages whose CDR does not decode (kept as None).
    """

    stamps: I64
    images: JpegColumn
    file_stamps: I64
    corrupt: int


def decode_images(raw: Raw, topic: str) -> ImageRead:
    """Decodes an image topic of `raw`, a message at a time (through the registry's decoder), onto its spill.

    A bad message is kept as a None image at its stamp (its log time where it does not decode), as a corrupt
    JPEG is: the slicer counts it as a dropped frame.
    """
    spec = IMAGE._replace(name=topic)
    stamps: list[int] = []
    offsets: list[int] = []
    lengths: list[int] = []
    corrupt = 0
    for s in raw.spilled.get(topic, ()):  # every image message is on the spill
        m = RawMessage(s.schema, "cdr", s.log_time, raw.spill.read(s.offset, s.length))
        read = decode_messages((m,), spec, bad="keep")
        corrupt += read.corrupt
        if not len(read):
            continue  # a stamp past 2^63 - 1 ns
        jpeg = read.payloads[0]
        stamps.append(int(read.stamps[0]))
        if jpeg is None:
            offset, n = 0, -1
        elif m.data.endswith(jpeg):  # a CompressedImage's JPEG ends its CDR: it is on the spill already
            offset, n = s.offset + s.length - len(jpeg), len(jpeg)
        else:
            offset, n = raw.spill.append(jpeg)
        offsets.append(offset)
        lengths.append(n)
    file_stamps = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(file_stamps, kind="stable")
    column = JpegColumn(raw.spill, np.asarray(offsets, np.int64)[order], np.asarray(lengths, np.int64)[order])
    return ImageRead(file_stamps[order], column, file_stamps, corrupt)
