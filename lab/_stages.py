"""A study's wall time per stage, kept in out_dir/stages.json so a resumed study keeps its earlier times."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic

from .config import STAGES


class Stages:
    """Wall time of every stage, kept in out_dir/stages.json so a resumed study keeps its earlier times. A
    deployment's time is its trials' and its report's, summed: what it takes in sequence, wherever it ran."""

    def __init__(self, out: Path) -> None:
        self.path = out / STAGES
        self.times: dict[str, float] = json.loads(self.path.read_text()) if self.path.exists() else {}
        self.timed: set[str] = set()  # the stages timed in this run (a stage run again starts from 0)

    def add(self, name: str, seconds: float) -> None:
        earlier = self.times.get(name, 0.0) if name in self.timed else 0.0
        self.times[name] = round(earlier + seconds, 2)
        self.timed.add(name)
        write_text_atomic(self.path, json.dumps(self.times, indent=2) + "\n")

    def run(self, name: str, work: Callable[[], Any]) -> Any:
        """Runs `work` in this process and times it as stage `name` (the DAgger rounds' steps)."""
        start = time.perf_counter()
        result = work()
        self.times[name] = round(time.perf_counter() - start, 2)
        write_text_atomic(self.path, json.dumps(self.times, indent=2) + "\n")
        return result
