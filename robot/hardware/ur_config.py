"""The robot TOML of a real UR arm: host, speed and acceleration limits, the camera's TCP (hand-eye) pose,
payload and camera settings, the other cameras (`[cameras.NAME]`) and the TCP wrench (`[wrench]`).
`robot/hardware/ur5e_example.toml` documents every key; docs/hardware.md says how to measure them.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..errors import RobotError
from ..task.rig import WRIST_CAMERA
from .camera import CameraConfig
from .cameras import MountedCamera, mounted_cameras, parse_camera_sources
from .wrench import WrenchConfig

_KEYS: dict[str, set[str]] = {
    "robot": {
        "host",
        "model",
        "max_linear_speed",
        "max_angular_speed",
        "linear_acceleration",
        "stop_deceleration",
        "watchdog_hz",
        "workspace",
    },
    "tcp": {"pose"},
    "payload": {"mass_kg", "cog"},
    "camera": {"source", "width", "height", "fps", "fourcc", "jpeg_passthrough", "fovy_deg"},
    "wrench": {"enabled", "rate_hz", "reference", "zero_s"},
}
_CAMERAS = "cameras"  # a table of tables, one per camera other than the wrist camera (cameras.py)


@dataclass(frozen=True)
class UrConfig:
    """A UR arm with a wrist camera, as the robot TOML describes it.

    Attributes:
        host: the controller's IP address or host name.
        model: the arm model the file was written for ("ur5e"); recorded, and checked against the model the
            controller reports where it reports one.
        max_linear_speed: cap on the commanded TCP linear speed [m/s] (the norm of vx, vy, vz).
        max_angular_speed: cap on the commanded angular speed [rad/s] (the norm of wx, wy, wz).
        linear_acceleration: speedL's tool acceleration [m/s^2]: how fast a new twist is reached.
        stop_deceleration: speedStop's deceleration [m/s^2] at the end of a session.
        watchdog_hz: the controller stops the arm if demotape commands it less often than this [Hz].
        tcp_pose: the camera's optical frame in the flange frame (the hand-eye transform) as a UR pose
            (x, y, z [m], rx, ry, rz rotation vector [rad]); set as the controller's TCP, so the poses and
            twists demotape reads and sends are the camera's.
        payload_mass_kg: camera and mount mass [kg], set on the controller (None: keep the controller's).
        payload_cog: the payload's centre of gravity from the flange [m] (None: keep the controller's).
        camera: the wrist camera.
        cameras: the other cameras (`[cameras.NAME]`), each at its own rate, none faster than the wrist camera.
        wrench: the TCP wrench as the wrist force/torque sensor (`[wrench]`; off unless enabled).
        workspace: the safety workspace TOML for this cell (relative paths are from the robot TOML).
        path: the file this came from (error messages, metadata).
    """

    host: str
    camera: CameraConfig
    model: str = "ur5e"
    max_linear_speed: float = 0.1
    max_angular_speed: float = 0.5
    linear_acceleration: float = 0.5
    stop_deceleration: float = 2.0
    watchdog_hz: float = 10.0
    tcp_pose: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    payload_mass_kg: float | None = None
    payload_cog: tuple[float, float, float] | None = None
    cameras: tuple[MountedCamera, ...] = ()
    wrench: WrenchConfig = field(default_factory=WrenchConfig)
    workspace: Path | None = None
    path: Path | None = None

    def __post_init__(self) -> None:
        where = f"{self.path}: " if self.path else ""
        positive = ("max_linear_speed", "max_angular_speed", "linear_acceleration", "stop_deceleration", "watchdog_hz")
        for key in positive:
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise RobotError(f"{where}robot.{key} must be a number > 0, got {value!r}")
        # Beyond UR's own limits for speedL (ur_rtde refuses > 3.14 m/s and > 5 m/s^2): surely a unit slip.
        if self.max_linear_speed > 1.0 or self.linear_acceleration > 5.0:
            raise RobotError(f"{where}robot.max_linear_speed must be <= 1 m/s and linear_acceleration <= 5 m/s^2")
        if not self.host:
            raise RobotError(f"{where}robot.host is empty; give the controller's IP address")
        if len(self.tcp_pose) != 6 or not all(math.isfinite(v) for v in self.tcp_pose):
            raise RobotError(f"{where}tcp.pose must be 6 finite numbers [x, y, z, rx, ry, rz], got {self.tcp_pose!r}")
        if self.payload_mass_kg is not None and not 0 <= self.payload_mass_kg <= 5.0:
            raise RobotError(f"{where}payload.mass_kg must be in [0, 5] kg (UR5e), got {self.payload_mass_kg}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (stored in the session metadata); `cameras` and `wrench` only where set, as
        the sessions before them were."""
        d = asdict(self)
        d["camera"] = self.camera.to_dict()
        if not self.cameras:
            del d["cameras"]
        if self.wrench == WrenchConfig():
            del d["wrench"]
        for key in ("workspace", "path"):
            d[key] = None if d[key] is None else str(d[key])
        return d


def _floats(value: Any, n: int, key: str, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n or not all(isinstance(v, int | float) for v in value):
        raise RobotError(f"{where}: {key} must be a list of {n} numbers, got {value!r}")
    return tuple(float(v) for v in value)


def load_ur_config(path: str | Path, camera_source: str | None = None) -> UrConfig:
    """Reads a robot TOML (see robot/hardware/ur5e_example.toml).

    Args:
        path: the file.
        camera_source: the CLI's --camera: replaces the wrist camera's `camera.source` (`/dev/video0`), or
            names each camera's source (`wrist=/dev/video0,scene=/dev/video2`).

    Raises:
        RobotError: a missing file, bad TOML, an unknown or missing key, or a value out of range; the message
            names the file and the key.
    """
    path = Path(path)
    raw = _read_tables(path)
    robot, tcp, payload, cam, wrench = (raw.get(t, {}) for t in ("robot", "tcp", "payload", "camera", "wrench"))
    if "host" not in robot:
        raise RobotError(f"{path}: robot.host is missing (the controller's IP address)")
    sources = parse_camera_sources(camera_source)
    source = sources.pop(WRIST_CAMERA, None) or cam.get("source")
    if not source:
        raise RobotError(f"{path}: camera.source is missing (a /dev/video device or a file); or pass --camera")
    try:
        camera = CameraConfig(**{**cam, "source": str(source)})
    except TypeError as err:
        raise RobotError(f"{path}: bad [camera] table: {err}") from None
    except RobotError as err:
        raise RobotError(f"{path}: {err}".replace("CameraConfig.", "camera.")) from None
    try:
        wrench_config = WrenchConfig(**wrench)
    except TypeError as err:
        raise RobotError(f"{path}: bad [wrench] table: {err}") from None
    except RobotError as err:
        raise RobotError(f"{path}: {err}") from None
    workspace = robot.get("workspace")
    numbers = {k: v for k, v in robot.items() if k not in ("host", "model", "workspace")}
    return UrConfig(
        host=str(robot["host"]),
        camera=camera,
        model=str(robot.get("model", "ur5e")),
        tcp_pose=_floats(tcp["pose"], 6, "tcp.pose", str(path)) if "pose" in tcp else (0.0,) * 6,
        payload_mass_kg=float(payload["mass_kg"]) if "mass_kg" in payload else None,
        payload_cog=_floats(payload["cog"], 3, "payload.cog", str(path)) if "cog" in payload else None,  # type: ignore[arg-type]
        cameras=mounted_cameras(raw.get(_CAMERAS, {}), sources, camera.fps, str(path)),
        wrench=wrench_config,
        workspace=None if workspace is None else (path.parent / str(workspace)),
        path=path,
        **numbers,
    )


def _read_tables(path: Path) -> dict[str, Any]:
    """The TOML's tables, every table and key checked against the known ones.

    Raises:
        RobotError: a missing or unreadable file, bad TOML, an unknown table or key.
    """
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise RobotError(f"robot config not found: {path}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise RobotError(f"cannot read robot config {path}: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise RobotError(f"{path} is not valid TOML: {err}") from None
    unknown = sorted(set(raw) - {*_KEYS, _CAMERAS})
    if unknown:
        raise RobotError(f"{path}: unknown table(s) {unknown}; valid: {sorted({*_KEYS, _CAMERAS})}")
    for table, keys in _KEYS.items():
        section = raw.get(table, {})
        if not isinstance(section, dict):
            raise RobotError(f"{path}: {table} must be a table ([{table}])")
        extra = sorted(set(section) - keys)
        if extra:
            raise RobotError(f"{path}: unknown key(s) {[f'{table}.{k}' for k in extra]}; valid: {sorted(keys)}")
    return raw
