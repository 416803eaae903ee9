"""A slice input's sensors beyond the wrist camera (docs/format.md, "Sensors beyond the wrist camera"): its other
cameras' frames, the wrist wrench and the gripper, decoded from demotape's topic names; and the refusals of an
input whose sensors cannot give a row's columns (a wrench with NaN, a camera that never sends a frame).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from demotape.recorder import SESSION_METADATA
from demotape.recorder import topics as session_topics
from demotape.recorder.read import decode_messages

from ._collect import Raw
from ._images import decode_images
from ._spill import JpegColumn, missing
from .errors import DatasetError

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]


@dataclass
class SensorSeries:
    """A sampled signal: stamps [ns] sorted, values (N, D) float64 in the topic's columns' units."""

    stamps: I64
    values: F64


@dataclass
class CameraInput:
    """One camera other than the wrist camera: its frames that are whole JPEGs, in stamp order.

    Attributes:
        name: the camera's name (`/camera/NAME/image/compressed`).
        stamps: capture stamps [ns].
        images: the JPEG bytes, as recorded.
        spec: its `cameras` metadata entry (docs/format.md), {} where the input has none.
    """

    name: str
    stamps: I64
    images: Sequence[bytes | None]
    spec: dict[str, Any] = field(default_factory=dict)

    @property
    def topic(self) -> str:
        """Its image topic."""
        return session_topics.camera_image(self.name).name


@dataclass
class SensorInput:
    """What an input has beyond the wrist camera, the twist and the pose; each part None (or {}) where it has none.

    Attributes:
        cameras: the other cameras by name, in the metadata's order, then any others the file has by name.
        wrench: /wrench samples (fx, fy, fz, tx, ty, tz) [N, N m], tool0 frame.
        wrench_spec: the `wrench` metadata entry ({} where the input has none).
        gripper: /gripper/command (0 open to 1 closed).
        opening: /gripper/state, the opening [m].
    """

    cameras: dict[str, CameraInput] = field(default_factory=dict)
    wrench: SensorSeries | None = None
    wrench_spec: dict[str, Any] = field(default_factory=dict)
    gripper: SensorSeries | None = None
    opening: SensorSeries | None = None

    def names(self) -> tuple[tuple[str, ...], bool, bool, bool]:
        """What it has, to compare inputs: its cameras, whether a wrench, a gripper command, an opening."""
        return tuple(self.cameras), self.wrench is not None, self.gripper is not None, self.opening is not None

    def describe(self) -> str:
        """One phrase for a person: "cameras scene, wrench, gripper" or "no sensors"."""
        cams, wrench, gripper, opening = self.names()
        parts = [f"cameras {', '.join(cams)}"] if cams else []
        parts += [w for w, has in (("wrench", wrench), ("gripper command", gripper), ("gripper state", opening)) if has]
        return ", ".join(parts) or "no sensors beyond the wrist camera"


def _listed_cameras(metadata: dict[str, dict[str, str]], path: Path) -> list[dict[str, Any]]:
    """The `cameras` metadata entries (docs/format.md), each with a `name`.

    Raises:
        DatasetError: the key is there but is not a JSON list of objects with a name.
    """
    text = metadata.get(SESSION_METADATA, {}).get("cameras")
    if text is None:
        return []
    try:
        cameras = json.loads(text)
    except ValueError:
        cameras = None
    if not (isinstance(cameras, list) and all(isinstance(c, dict) and isinstance(c.get("name"), str) for c in cameras)):
        raise DatasetError(f"{path}: metadata key 'cameras' is not a JSON list of cameras with a name: {text[:80]!r}")
    return cameras


def _wrench_spec(metadata: dict[str, dict[str, str]]) -> dict[str, Any]:
    try:
        spec = json.loads(metadata.get(SESSION_METADATA, {}).get("wrench", "{}"))
    except ValueError:
        return {}
    return spec if isinstance(spec, dict) else {}


def _series(raw: Raw, spec: session_topics.TopicSpec) -> SensorSeries | None:
    """A sensor topic's samples (None where it has none)."""
    read = decode_messages(raw.messages.get(spec.name, ()), spec)
    return SensorSeries(read.stamps, read.values) if len(read) else None


def _camera(raw: Raw, name: str, spec: dict[str, Any], path: Path) -> CameraInput:
    """Camera `name`'s whole frames.

    Raises:
        DatasetError: it never sends a (whole) frame.
    """
    topic = session_topics.camera_image(name).name
    read = decode_images(raw, topic)
    good = ~missing(read.images)
    if not good.any():
        heard = f"{len(read.stamps)} messages, none a whole JPEG" if len(read.stamps) else "no message"
        raise DatasetError(f"{path}: camera {name!r} never sends a frame on {topic} ({heard}): refused")
    keep = np.flatnonzero(good)  # its whole frames, still on the spill
    images = JpegColumn(raw.spill, read.images.offsets[keep], read.images.lengths[keep])
    return CameraInput(name, read.stamps[keep], images, spec)


def _refuse_nonfinite(wrench: SensorSeries, path: Path) -> None:
    bad = np.flatnonzero(~np.all(np.isfinite(wrench.values), axis=1))
    if len(bad):
        at = (int(wrench.stamps[bad[0]]) - int(wrench.stamps[0])) / 1e9
        raise DatasetError(
            f"{path}: {session_topics.WRENCH.name} holds {len(bad)} NaN or infinite samples (the first {at:.2f} s "
            "after its first sample): refused; `demotape check` shows them"
        )


def read_sensors(raw: Raw, path: Path) -> SensorInput | None:
    """The sensors of an input by demotape's topic names; None where it has none.

    A camera counts when the metadata lists it or any of its topics is in the file.

    Raises:
        DatasetError: a wrench sample is NaN or infinite, or a camera never sends a frame (one line naming
            the file and the topic).
    """
    listed = {c["name"]: c for c in _listed_cameras(raw.metadata, path)}
    found = sorted({n for t in raw.msgtypes if (n := session_topics.camera_of(t)) is not None} - set(listed))
    cameras = {name: _camera(raw, name, listed.get(name, {}), path) for name in (*listed, *found)}
    wrench = _series(raw, session_topics.WRENCH)
    if wrench is not None:
        _refuse_nonfinite(wrench, path)
    elif "wrench" in raw.metadata.get(SESSION_METADATA, {}):
        topic = session_topics.WRENCH.name
        raise DatasetError(f"{path}: the metadata lists a wrench sensor, but {topic} has no sample: refused")
    sensors = SensorInput(
        cameras,
        wrench,
        _wrench_spec(raw.metadata),
        _series(raw, session_topics.GRIPPER_COMMAND),
        _series(raw, session_topics.GRIPPER_STATE),
    )
    return sensors if any(sensors.names()) else None
