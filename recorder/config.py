"""The recorder room's settings (`RecordConfig`, `TeleopConfig`), importable without the sim: the CLI derives
`record`'s and `teleop`'s flags from them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from demotape.robot.config import TeacherConfig
from demotape.robot.input_mapping import DEVICE_NAMES

from .errors import RecorderError


@dataclass(frozen=True)
class RecordConfig:
    """Settings of `demotape record`.

    Attributes:
        out_dir: directory the session file goes to (created if missing).
        minutes: session length on the session clock [min].
        seed: seeds the teacher (and so the whole session).
        camera_size: square camera image size [px].
        jpeg_quality: JPEG quality of the camera topic (1-100).
        realtime: pace the sim to the wall clock, as hardware runs (otherwise as fast as it can).
        workspace: safety workspace TOML file; None is the default for the cup scene.
        compression: MCAP chunk compression, "zstd", "lz4" or "none".
        task: task name stored in the metadata.
        teacher: the scripted teacher's settings.
    """

    out_dir: Path
    minutes: float = 2.0
    seed: int = 0
    camera_size: int = 224
    jpeg_quality: int = 90
    realtime: bool = False
    workspace: Path | None = None
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    task: str = "cup"
    teacher: TeacherConfig = field(default_factory=TeacherConfig)

    def __post_init__(self) -> None:
        if not (self.minutes > 0 and math.isfinite(self.minutes)):
            raise RecorderError(f"RecordConfig.minutes must be > 0, got {self.minutes}")
        if not 16 <= self.camera_size <= 4096:
            raise RecorderError(f"RecordConfig.camera_size must be in [16, 4096] px, got {self.camera_size}")
        if not 1 <= self.jpeg_quality <= 100:
            raise RecorderError(f"RecordConfig.jpeg_quality must be in [1, 100], got {self.jpeg_quality}")
        if self.compression not in ("zstd", "lz4", "none"):
            raise RecorderError(f"RecordConfig.compression must be zstd, lz4 or none, got {self.compression!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        d = asdict(self)
        d["out_dir"] = str(self.out_dir)
        d["workspace"] = None if self.workspace is None else str(self.workspace)
        return d


# Without --minutes a session runs until Ctrl-C, at most this long.
MAX_MINUTES = 8 * 60.0


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of `demotape teleop`.

    Attributes:
        out_dir: directory the session file goes to (created if missing).
        device: "gamepad" or "spacemouse".
        device_name: which one (a substring of the name `demotape devices` lists; "" for the first).
        mapping: the mapping TOML; None is the shipped default for the device.
        minutes: session length [min]; None runs until Ctrl-C (at most MAX_MINUTES).
        realtime: pace the sim to the wall clock (a person is at the controls; off only for tests).
        camera_size: square sim camera image size [px].
        jpeg_quality: JPEG quality of the camera topic (1-100).
        workspace: safety workspace TOML; None is the cup scene's default.
        task: task name stored in the metadata.
    """

    out_dir: Path
    device: str = "gamepad"
    device_name: str = ""
    mapping: Path | None = None
    minutes: float | None = None
    realtime: bool = True
    camera_size: int = 224
    jpeg_quality: int = 90
    workspace: Path | None = None
    task: str = "cup"

    def __post_init__(self) -> None:
        if self.device not in DEVICE_NAMES:
            raise RecorderError(f"TeleopConfig.device must be one of {', '.join(DEVICE_NAMES)}, got {self.device!r}")
        if self.minutes is not None and not (self.minutes > 0 and math.isfinite(self.minutes)):
            raise RecorderError(f"TeleopConfig.minutes must be > 0, got {self.minutes}")
        if not 1 <= self.jpeg_quality <= 100:
            raise RecorderError(f"TeleopConfig.jpeg_quality must be in [1, 100], got {self.jpeg_quality}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        d = asdict(self)
        for key in ("out_dir", "mapping", "workspace"):
            d[key] = None if d[key] is None else str(d[key])
        return d
