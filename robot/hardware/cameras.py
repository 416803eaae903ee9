"""A real arm's cameras beyond the wrist camera: the robot TOML's `[cameras.NAME]` tables, the CLI's
`--camera wrist=/dev/video0,scene=/dev/video2`, and the open cameras (`CameraRig`) whose newest frames each
tick's `Observation.cameras` holds.

Each camera is an `OpenCVCamera` on its own reader thread, its frames stamped when they arrive (the wall clock,
the session clock of a real arm), at its own rate. The wrist camera stays `[camera]` and paces the loop; the
others are read without waiting: a tick takes the newest frame each has, and the recorder writes a frame once.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import RobotError
from ..task.rig import CAMERA_MOUNTS, WRIST_CAMERA, CameraSpec
from ..types import CameraFrame
from .camera import CameraConfig, OpenCVCamera

# A camera's name is part of its topics (/camera/NAME/image/compressed) and frame id (NAME_optical).
_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,31}$")
# The keys of a `[cameras.NAME]` table: the wrist camera's `[camera]` keys and where the camera is.
CAMERA_KEYS = {"source", "width", "height", "fps", "fourcc", "jpeg_passthrough", "fovy_deg"}
MOUNT_KEYS = {"mount", "position", "look_at"}


@dataclass(frozen=True)
class MountedCamera:
    """A camera other than the wrist camera: how it is opened and where it looks.

    Attributes:
        name: its name (lowercase letters, digits, - or _; not "wrist").
        camera: how it is opened (its `fovy_deg` is required: the camera_info intrinsics come from it).
        mount: "world" (fixed in the cell; `position` and `look_at` in the base frame) or "flange" (on the
            arm; in the flange frame).
        position: where the camera is [m].
        look_at: a point on its optical axis [m].
    """

    name: str
    camera: CameraConfig
    mount: str = "world"
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    look_at: tuple[float, float, float] = (0.0, 0.0, -1.0)

    def spec(self) -> CameraSpec:
        """The camera as the session metadata and its camera_info describe it (size, intrinsics, rate)."""
        c = self.camera
        fovy = 60.0 if c.fovy_deg is None else float(c.fovy_deg)
        return CameraSpec(self.name, self.mount, self.position, self.look_at, c.width, c.height, fovy, c.fps)


def parse_camera_sources(text: str | None) -> dict[str, str]:
    """`--camera`'s value by camera name: `/dev/video0` is the wrist camera's source, `wrist=/dev/video0,
    scene=/dev/video2` names each camera's.

    Raises:
        RobotError: an empty source or name, a name given twice, or a bad name.
    """
    if not text:
        return {}
    if "=" not in text:
        return {WRIST_CAMERA: text}
    out: dict[str, str] = {}
    for part in text.split(","):
        name, sep, source = (s.strip() for s in part.partition("="))
        if not sep or not name or not source:
            raise RobotError(f"--camera {text!r}: each entry is NAME=SOURCE (wrist=/dev/video0,scene=/dev/video2)")
        if not _NAME.match(name):
            raise RobotError(f"--camera: camera name {name!r} must be lowercase letters, digits, - or _")
        if name in out:
            raise RobotError(f"--camera: camera {name!r} is given twice")
        out[name] = source
    return out


def mounted_cameras(tables: Any, sources: Mapping[str, str], wrist_fps: float, where: str) -> tuple[MountedCamera, ...]:
    """The `[cameras.NAME]` tables, their sources replaced by the CLI's.

    Args:
        tables: the TOML's `cameras` table ({} when absent).
        sources: `--camera`'s sources by name (the wrist camera's left out).
        wrist_fps: the wrist camera's rate [Hz]: no other camera may be faster (the loop runs at it).
        where: the robot TOML's path, for messages.

    Raises:
        RobotError: a bad table, key or value, or a `--camera` name the TOML does not describe; the message
            names the file and the key.
    """
    if not isinstance(tables, dict) or not all(isinstance(t, dict) for t in tables.values()):
        raise RobotError(f"{where}: cameras must be tables [cameras.NAME] (docs/hardware.md, 'More cameras')")
    unknown = sorted(set(sources) - set(tables))
    if unknown:
        raise RobotError(
            f"{where}: --camera names {unknown}, which the robot TOML does not describe; add a [cameras.NAME] "
            f"table with its mount, position, look_at and fovy_deg (valid: {sorted({WRIST_CAMERA, *tables})})"
        )
    return tuple(_mounted(name, table, sources.get(name), wrist_fps, where) for name, table in tables.items())


def _mounted(name: str, table: dict[str, Any], source: str | None, wrist_fps: float, where: str) -> MountedCamera:
    key = f"cameras.{name}"
    if name == WRIST_CAMERA or not _NAME.match(name):
        raise RobotError(f"{where}: [{key}]: a camera name is lowercase letters, digits, - or _, and not 'wrist'")
    extra = sorted(set(table) - CAMERA_KEYS - MOUNT_KEYS)
    if extra:
        raise RobotError(
            f"{where}: unknown key(s) {[f'{key}.{k}' for k in extra]}; valid: {sorted(CAMERA_KEYS | MOUNT_KEYS)}"
        )
    for needed in ("position", "look_at", "fovy_deg"):
        if needed not in table:
            raise RobotError(f"{where}: {key}.{needed} is missing (a camera other than the wrist camera needs it)")
    if not (source or table.get("source")):
        raise RobotError(
            f"{where}: {key}.source is missing (a /dev/video device or a file); or pass --camera {name}=..."
        )
    mount = table.get("mount", "world")
    if mount not in CAMERA_MOUNTS:
        raise RobotError(f"{where}: {key}.mount must be one of {list(CAMERA_MOUNTS)}, got {mount!r}")
    position, look_at = (_point(table[k], f"{key}.{k}", where) for k in ("position", "look_at"))
    if position == look_at:
        raise RobotError(f"{where}: {key}.look_at must differ from its position")
    try:
        settings: dict[str, Any] = {k: v for k, v in table.items() if k in CAMERA_KEYS}
        camera = CameraConfig(**{**settings, "source": str(source or table["source"])})
    except TypeError as err:
        raise RobotError(f"{where}: bad [{key}] table: {err}") from None
    except RobotError as err:
        raise RobotError(f"{where}: {err}".replace("CameraConfig.", f"{key}.")) from None
    if camera.fps > wrist_fps + 1e-9:
        raise RobotError(
            f"{where}: {key}.fps {camera.fps:g} is above the wrist camera's {wrist_fps:g} (the loop's rate)"
        )
    if camera.fovy_deg is None or not 1.0 <= camera.fovy_deg <= 179.0:
        raise RobotError(f"{where}: {key}.fovy_deg must be in [1, 179] deg, got {camera.fovy_deg!r}")
    return MountedCamera(name, camera, mount, position, look_at)


def _point(value: Any, key: str, where: str) -> tuple[float, float, float]:
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, int | float) for v in value)):
        raise RobotError(f"{where}: {key} must be a list of 3 numbers [m], got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


def open_camera(name: str, config: CameraConfig) -> OpenCVCamera:
    """Opens one camera; its errors name the camera.

    Raises:
        RobotError: the camera does not open, ignores a setting or gives no frame (one line naming it).
    """
    try:
        return OpenCVCamera(config)
    except RobotError as err:
        raise RobotError(f"camera {name!r}: {err}") from None


class CameraRig:
    """The open cameras other than the wrist camera, by name; `frames` gives each one's newest frame.

    Args:
        cameras: the cameras to open, in order.

    Raises:
        RobotError: a camera that does not open (the ones already opened are closed again).
    """

    def __init__(self, cameras: tuple[MountedCamera, ...] = ()) -> None:
        self.specs = tuple(c.spec() for c in cameras)
        self._open: dict[str, OpenCVCamera] = {}
        try:
            for c in cameras:
                self._open[c.name] = open_camera(c.name, c.camera)
        except BaseException:
            self.close()
            raise
        self._mounts = {
            c.name: {"mount": c.mount, "position": list(c.position), "look_at": list(c.look_at)} for c in cameras
        }

    def frames(self) -> dict[str, CameraFrame]:
        """The newest frame of each camera (a stalled camera's stays its last: the recorder writes it once)."""
        out: dict[str, CameraFrame] = {}
        for name, camera in self._open.items():
            frame = camera.read(0.0)
            if frame is not None:
                out[name] = CameraFrame(frame.stamp_ns, frame.image, frame.jpeg)
        return out

    def settings(self) -> dict[str, dict[str, Any]]:
        """Each camera's settings as read back, and its mount, for the metadata."""
        return {name: {**camera.settings(), **self._mounts[name]} for name, camera in self._open.items()}

    def close(self) -> None:
        """Releases every camera (idempotent)."""
        for camera in self._open.values():
            with contextlib.suppress(RobotError):
                camera.close()
