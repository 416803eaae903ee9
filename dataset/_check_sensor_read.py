"""What `check` reads of a session's sensors beyond the wrist camera (docs/format.md, "Sensors beyond the wrist
camera"): per named camera its frames (stamps, hashes, thumbnails, how late each was logged), the wrist wrench
and what the metadata says of both."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from demotape.recorder import SessionRead, topics
from demotape.recorder.config import CheckConfig
from demotape.recorder.read import RawMessage, decode_messages

from ._check_frames import pixel_hash

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
COMPRESSED_IMAGE = topics.IMAGE.msgtype
# The sensor topics `check` decodes, each only as the type the format gives it.
SENSOR_SPECS = tuple(s._replace(accepts=()) for s in (topics.WRENCH, topics.GRIPPER_COMMAND, topics.GRIPPER_STATE))


@dataclass
class CameraTrack:
    """One named camera's frames, in stamp order.

    Attributes:
        name: the camera's name.
        topic: its image topic.
        stamps: capture stamps [ns].
        hashes: per frame, a hash of its decoded pixels (of its bytes where it does not decode): a frozen camera
            repeats them exactly (a world camera sees the arm move in a small part of its view, which a
            thumbnail's tolerance would miss).
        thumbs: None (frames are compared by `hashes` alone).
        rate_hz: its `rate_hz` in the metadata, None where not listed.
        lag_ns: per frame, how much later after its capture it was logged than the wrist frames are (its log time
            less its stamp, less the wrist frames' median of the same) [ns]; None where it cannot be told.
    """

    name: str
    topic: str
    stamps: I64
    hashes: npt.NDArray[np.uint64]
    thumbs: npt.NDArray[np.uint8] | None
    rate_hz: float | None
    lag_ns: I64 | None = None


@dataclass
class SensorTracks:
    """A session's sensors as `check` sees them.

    Attributes:
        cameras: every named camera the metadata lists or the file has a topic of, by name (one that never sent
            a frame has no stamps).
        wrench_t: /wrench sample stamps [ns] (None: the session has no wrench sensor).
        wrench: the samples (N x 6) [N, N m].
        wrench_spec: the `wrench` metadata entry ({} where there is none): `range_force`, `range_torque`, ...
    """

    cameras: dict[str, CameraTrack] = field(default_factory=dict)
    wrench_t: I64 | None = None
    wrench: F64 = field(default_factory=lambda: np.zeros((0, 6)))
    wrench_spec: dict[str, Any] = field(default_factory=dict)


def _json(meta: dict[str, str], key: str) -> Any:
    try:
        return json.loads(meta[key]) if key in meta else None
    except ValueError:
        return None


def _listed(meta: dict[str, str]) -> dict[str, dict[str, Any]]:
    cameras = _json(meta, "cameras")
    if not isinstance(cameras, list):
        return {}
    return {c["name"]: c for c in cameras if isinstance(c, dict) and isinstance(c.get("name"), str)}


def _log_lag(raw: list[RawMessage], stamps_in_file_order: I64) -> I64 | None:
    """Per message, log time less header stamp [ns], in stamp order; None where messages did not all decode."""
    if len(raw) != len(stamps_in_file_order):
        return None
    lag = np.array([m.log_time for m in raw], dtype=np.int64) - stamps_in_file_order
    return lag[np.argsort(stamps_in_file_order, kind="stable")]


def _camera(
    rec: SessionRead, name: str, spec: dict[str, Any], wrist_lag: float | None, config: CheckConfig
) -> CameraTrack:
    image = topics.camera_image(name)
    raw = rec.raw.get(image.name, [])
    read = decode_messages(raw, image._replace(accepts=()), bad="keep")
    kept = [k for k, p in enumerate(read.payloads) if p is not None]
    images = [read.payloads[k] for k in kept]
    lag = _log_lag(raw, read.file_stamps)
    rate = spec.get("rate_hz")
    return CameraTrack(
        name,
        image.name,
        read.stamps[kept],
        np.array([pixel_hash(b) for b in images], dtype=np.uint64),
        None,
        float(rate) if isinstance(rate, int | float) and rate > 0 else None,
        None if lag is None or wrist_lag is None else lag[kept] - round(wrist_lag),
    )


def read_sensor_tracks(rec: SessionRead, config: CheckConfig) -> SensorTracks | None:
    """The sensors of a session read with `SENSOR_SPECS` and CompressedImage kept by type; None without any."""
    meta = rec.session
    listed = _listed(meta)
    names = [*listed, *sorted({n for t in rec.types if (n := topics.camera_of(t)) is not None} - set(listed))]
    wrist_raw = rec.raw.get(topics.IMAGE.name, [])
    wrist = _log_lag(wrist_raw, rec.topics[topics.IMAGE.name].file_stamps) if wrist_raw else None
    wrist_lag = float(np.median(wrist)) if wrist is not None and len(wrist) else None
    cameras = {n: _camera(rec, n, listed.get(n, {}), wrist_lag, config) for n in names}
    wrench = rec.topics[topics.WRENCH.name]
    spec = _json(meta, "wrench")
    has_wrench = len(wrench) > 0 or isinstance(spec, dict) or topics.WRENCH.name in rec.types
    if not cameras and not has_wrench:
        return None
    return SensorTracks(
        cameras,
        wrench.stamps if has_wrench else None,
        wrench.values,
        spec if isinstance(spec, dict) else {},
    )
