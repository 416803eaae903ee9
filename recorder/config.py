"""The recorder room's settings (`RecordConfig`, `TeleopConfig`), importable without the sim: the CLI derives
`record`'s and `teleop`'s flags from them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from demotape.robot.config import TeacherConfig, check_camera_size
from demotape.robot.devices.input_mapping import DEVICE_NAMES

from .errors import RecorderError
from .topics import DEFAULT_JPEG_QUALITY


@dataclass(frozen=True)
class RecordConfig:
    """Settings of `demotape record`.

    Attributes:
        out_dir: directory the session file goes to (created if missing).
        minutes: session length on the session clock [min]; a demo in progress then is finished first (a few
            seconds over, at most the teacher's demo timeout).
        seed: seeds the teacher (and so the whole session).
        camera_size: square camera image size [px].
        jpeg_quality: JPEG quality of the camera topic (1-100).
        realtime: pace the sim to the wall clock, as hardware runs (otherwise as fast as it can).
        speed: with `realtime`, the sim's clock runs this many times faster than the wall clock (a person's
            pace compressed K times: what a learner beside the session has K times less time for).
        workspace: safety workspace TOML file; None is the task's own (the cup scene's default unless the task
            has a [safety] table).
        compression: MCAP chunk compression, "zstd", "lz4" or "none".
        task: the task, a built-in name (`demotape tasks` lists them) or a task TOML file (docs/tasks.md): its
            scene, goal, demo starts and safety workspace; stored whole in the session's metadata.
        teacher: the scripted teacher's settings.
    """

    out_dir: Path
    minutes: float = 2.0
    seed: int = 0
    camera_size: int = 224
    jpeg_quality: int = DEFAULT_JPEG_QUALITY
    realtime: bool = False
    speed: float = 1.0
    workspace: Path | None = None
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    task: str = "cup"
    teacher: TeacherConfig = field(default_factory=TeacherConfig)

    def __post_init__(self) -> None:
        if not (self.minutes > 0 and math.isfinite(self.minutes)):
            raise RecorderError(f"RecordConfig.minutes must be > 0, got {self.minutes}")
        check_camera_size("RecordConfig.camera_size", self.camera_size, RecorderError)
        if not 1 <= self.jpeg_quality <= 100:
            raise RecorderError(f"RecordConfig.jpeg_quality must be in [1, 100], got {self.jpeg_quality}")
        if self.compression not in ("zstd", "lz4", "none"):
            raise RecorderError(f"RecordConfig.compression must be zstd, lz4 or none, got {self.compression!r}")
        if not (self.speed > 0 and math.isfinite(self.speed)):
            raise RecorderError(f"RecordConfig.speed must be > 0, got {self.speed}")
        if self.speed != 1.0 and not self.realtime:
            raise RecorderError("RecordConfig.speed paces a real-time session: give --realtime with --speed")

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
        workspace: safety workspace TOML; None is the task's own (the cup scene's default unless the task has
            a [safety] table).
        task: the task, a built-in name (`demotape tasks` lists them) or a task TOML file (docs/tasks.md): its
            scene, goal, demo starts and safety workspace; stored whole in the session's metadata.
    """

    out_dir: Path
    device: str = "gamepad"
    device_name: str = ""
    mapping: Path | None = None
    minutes: float | None = None
    realtime: bool = True
    camera_size: int = 224
    jpeg_quality: int = DEFAULT_JPEG_QUALITY
    workspace: Path | None = None
    task: str = "cup"

    def __post_init__(self) -> None:
        if self.device not in DEVICE_NAMES:
            raise RecorderError(f"TeleopConfig.device must be one of {', '.join(DEVICE_NAMES)}, got {self.device!r}")
        if self.minutes is not None and not (self.minutes > 0 and math.isfinite(self.minutes)):
            raise RecorderError(f"TeleopConfig.minutes must be > 0, got {self.minutes}")
        check_camera_size("TeleopConfig.camera_size", self.camera_size, RecorderError)
        if not 1 <= self.jpeg_quality <= 100:
            raise RecorderError(f"TeleopConfig.jpeg_quality must be in [1, 100], got {self.jpeg_quality}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        d = asdict(self)
        for key in ("out_dir", "mapping", "workspace"):
            d[key] = None if d[key] is None else str(d[key])
        return d


@dataclass(frozen=True)
class CheckConfig:
    """The thresholds of `demotape check` and of teleop's live camera warnings: the one place they are set
    (docs/cli.md lists them). The twist/image pairing rule is not a threshold: it is the slicer's
    (`dataset.MAX_TWIST_AGE_NS`, 100 ms).

    Attributes:
        frozen_s: camera frames that do not change for longer than this while the arm moves are a frozen
            camera [s].
        frozen_diff: frames whose 1/8-scale grey images differ from the stretch's first by less than this mean
            absolute value count as unchanged (0: only identical JPEG bytes do) [grey levels, 0-255].
        frozen_motion_m: the flange must move at least this far during a stretch of unchanged frames for them
            to be frozen rather than a robot at rest [m].
        frozen_flat_std: a frame whose 1/8-scale grey image is within this of its mean everywhere (standard
            deviation) shows a plain surface, which moving does not change: there only identical JPEG bytes
            count as unchanged [grey levels, 0-255].
        min_rate_fraction: a camera rate below this fraction of the configured one over `rate_window_s` is a
            sag.
        rate_window_s: the window the camera rate is measured over [s].
        max_gap_s: a longer interval between two camera frames is a gap [s].
        max_jitter_ms: frame intervals further than this from the configured period are jitter [ms].
        jitter_fraction: jitter is reported when more than this fraction of the intervals have it.
        idle_s: a stretch of a demo longer than this with the operator's stick at rest is idle [s].
        idle_speed: a teleop twist slower than this is at rest: linear part [m/s].
        idle_angular: ... and angular part [rad/s].
        outlier_z: a demo whose duration, path length or jerk is further than this many robust standard
            deviations (median and MAD of the logarithm) from the session's demos is an outlier.
        outlier_ratio: ... and at least this many times (or this fraction of) the median.
        min_demos: outliers are looked for in sessions with at least this many demos.
        min_kept_s: `--fix-suggest` drops a demo rather than trim it to less than this [s].
        min_stage_success: a staged task's session whose demos reach every stage less often than this share
            (dropped demos included) is reported [0-1].
    """

    frozen_s: float = 0.5
    frozen_diff: float = 0.5
    frozen_motion_m: float = 0.005
    frozen_flat_std: float = 2.0
    min_rate_fraction: float = 0.8
    rate_window_s: float = 1.0
    max_gap_s: float = 0.2
    max_jitter_ms: float = 8.0
    jitter_fraction: float = 0.01
    idle_s: float = 1.5
    idle_speed: float = 1e-3
    idle_angular: float = 5e-3
    outlier_z: float = 3.5
    outlier_ratio: float = 2.0
    min_demos: int = 6
    min_kept_s: float = 1.0
    min_stage_success: float = 0.95

    def __post_init__(self) -> None:
        for name in ("frozen_s", "rate_window_s", "max_gap_s", "max_jitter_ms", "idle_s", "outlier_z"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise RecorderError(f"CheckConfig.{name} must be > 0, got {value}")
        for name in ("frozen_diff", "frozen_motion_m", "frozen_flat_std", "idle_speed", "idle_angular", "min_kept_s"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise RecorderError(f"CheckConfig.{name} must be >= 0, got {value}")
        if not 0 < self.min_rate_fraction <= 1:
            raise RecorderError(f"CheckConfig.min_rate_fraction must be in (0, 1], got {self.min_rate_fraction}")
        if not 0 <= self.jitter_fraction < 1:
            raise RecorderError(f"CheckConfig.jitter_fraction must be in [0, 1), got {self.jitter_fraction}")
        if not self.outlier_ratio >= 1:
            raise RecorderError(f"CheckConfig.outlier_ratio must be >= 1, got {self.outlier_ratio}")
        if not 0 <= self.min_stage_success <= 1:
            raise RecorderError(f"CheckConfig.min_stage_success must be in [0, 1], got {self.min_stage_success}")
        if self.min_demos < 3:
            raise RecorderError(f"CheckConfig.min_demos must be >= 3, got {self.min_demos}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        return asdict(self)
