"""The player room's settings (`ReplayConfig`), importable without rerun or torch: the CLI derives `replay`'s
flags from it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .errors import PlayerError


@dataclass(frozen=True)
class ReplayConfig:
    """Settings of `demotape replay`.

    Attributes:
        sessions: session MCAP files to replay.
        policy: RUN_DIR/model.pt.
        out_dir: where report.json, replay.rrd and policy.mcap go (must not hold a replay, without force).
        window_s: length of the ranked error windows [s].
        top: how many worst windows to report.
        force: overwrite an earlier replay in out_dir.
    """

    sessions: tuple[Path, ...]
    policy: Path
    out_dir: Path
    window_s: float = 2.0
    top: int = 10
    force: bool = False

    def __post_init__(self) -> None:
        if not self.sessions:
            raise PlayerError("ReplayConfig.sessions: give at least one session")
        if not (self.window_s > 0 and math.isfinite(self.window_s)) or self.top < 1:
            raise PlayerError(f"ReplayConfig: window must be > 0 s and top >= 1, got {self.window_s}, {self.top}")
