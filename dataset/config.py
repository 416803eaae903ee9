"""The dataset room's settings (`SliceConfig`, `ExportConfig`), importable without pyarrow: the CLI derives
`slice`'s and `dataset export`'s flags from them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from .errors import DatasetError


@dataclass(frozen=True)
class SliceConfig:
    """Settings of `demotape slice`.

    Attributes:
        inputs: demotape session files, bare ROS 2 .mcap files, rosbag2 directories or LeRobot v3.0 dataset
            directories (each episode a demo).
        out_dir: where the shard directories go.
        minutes: the demo-clock lengths of the shards [min], e.g. (4, 8, 12, 16, 20).
        name: shard name prefix: shard M is `NAME-M`.
        fps: keep images evenly spaced at this many per second of recorded time (None: all).
        image_topic: image topic (default: demotape's, else the only image topic).
        twist_topic: teacher twist topic (default: /teleop/twist, else the only twist topic).
        max_gap_s: longest idle time between inputs that counts as demo time [s].
        demo_gap_s: in button-less bags, an image gap longer than this starts a new demo [s].
        val_fraction: share of demos held out for validation.
        seed: seeds the train/val split.
        corrections: use the record-button-on segments of deploy sessions (an operator's corrections during
            takeover) as demonstrations; their rows are marked `origin = "correction"` and their time counts
            on the demo clock like any demonstration's (human time).
        extend: an existing shard to extend (DAgger's aggregation): the new shard holds every row of it,
            then every demonstration and correction of the inputs after it on the demo clock; it is named
            `name` and `minutes` is not used.
        lerobot_action: LeRobot inputs: the feature holding the teacher twist, optionally with the indices or
            names of its (vx, vy, vz, wx, wy, wz) components, e.g. `action:0,1,2,3,4,5` (default: `action`,
            used only when it is 6-D and named vx ... wz).
        lerobot_image: LeRobot inputs: the camera feature (default: the only image or video feature).
        force: replace existing shards.
        command: the command line that asked for this (stored in the manifest).
    """

    inputs: tuple[Path, ...]
    out_dir: Path
    minutes: tuple[float, ...] = (4.0, 8.0, 12.0, 16.0, 20.0)
    name: str = "cup"
    fps: float | None = None
    image_topic: str | None = None
    twist_topic: str | None = None
    max_gap_s: float = 120.0
    demo_gap_s: float = 1.0
    val_fraction: float = 0.1
    seed: int = 0
    corrections: bool = True
    extend: Path | None = None
    lerobot_action: str | None = None
    lerobot_image: str | None = None
    force: bool = False
    command: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not self.inputs:
            raise DatasetError("SliceConfig.inputs: give at least one session file or bag")
        if not self.minutes or any(not (m > 0 and math.isfinite(m)) for m in self.minutes):
            raise DatasetError(f"SliceConfig.minutes must be positive numbers, got {self.minutes}")
        if len(set(self.minutes)) != len(self.minutes):
            raise DatasetError(f"SliceConfig.minutes has duplicates: {self.minutes}")
        if self.fps is not None and not self.fps > 0:
            raise DatasetError(f"SliceConfig.fps must be > 0, got {self.fps}")
        if not 0 <= self.val_fraction < 1:
            raise DatasetError(f"SliceConfig.val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.max_gap_s < 0 or self.demo_gap_s <= 0:
            raise DatasetError("SliceConfig.max_gap_s must be >= 0 and demo_gap_s > 0")
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise DatasetError(f"SliceConfig.name must be a plain file name, got {self.name!r}")
        if self.lerobot_action is not None and not self.lerobot_action.split(":", 1)[0]:
            raise DatasetError(f"SliceConfig.lerobot_action must name a feature, got {self.lerobot_action!r}")

    def shard_name(self, minutes: float) -> str:
        """`NAME-M`, with M printed without a trailing .0."""
        return f"{self.name}-{minutes:g}"

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        d = asdict(self)
        d["inputs"] = [str(p) for p in self.inputs]
        d["out_dir"] = str(self.out_dir)
        d["extend"] = None if self.extend is None else str(self.extend)
        d["command"] = list(self.command)
        return d


@dataclass(frozen=True)
class ExportConfig:
    """Settings of `demotape dataset export`.

    Attributes:
        shard: the shard directory to export.
        out_dir: the dataset directory to write (must not exist, unless `force`).
        to: the format: `lerobot`, a LeRobotDataset v3.0 (docs/dataset.md, "LeRobot").
        images: store the recorded JPEG bytes unchanged in an image column instead of encoding a video.
        fps: the dataset's frame rate [Hz], an integer as LeRobot requires (default: the highest rate at which
            every grid slot of every demo holds a recorded frame).
        task: the task string of every episode (default: the shard's name prefix, e.g. `cup`).
        vcodec: the video codec (libsvtav1 is LeRobot's default; h264 decodes almost anywhere).
        crf: the video quality (lower: better and larger).
        force: replace an existing dataset directory.
    """

    shard: Path
    out_dir: Path
    to: Literal["lerobot"]
    images: bool = False
    fps: int | None = None
    task: str | None = None
    vcodec: Literal["libsvtav1", "h264"] = "libsvtav1"
    crf: int = 30
    force: bool = False

    def __post_init__(self) -> None:
        if self.to != "lerobot":
            raise DatasetError(f"ExportConfig.to must be 'lerobot', got {self.to!r}")
        if self.fps is not None and not (isinstance(self.fps, int) and self.fps > 0):
            raise DatasetError(f"ExportConfig.fps must be a positive integer, got {self.fps!r}")
        if self.task is not None and not self.task.strip():
            raise DatasetError("ExportConfig.task must not be blank")
        if self.vcodec not in ("libsvtav1", "h264"):
            raise DatasetError(f"ExportConfig.vcodec must be libsvtav1 or h264, got {self.vcodec!r}")
        if not 0 <= self.crf <= 63:
            raise DatasetError(f"ExportConfig.crf must be in [0, 63], got {self.crf}")
