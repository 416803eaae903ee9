"""The LeRobot datasets of the tests: the ones LeRobot 0.7.1 wrote (tests/data/lerobot/, made by
tools/make_lerobot_fixture.py) and broken copies of them, each wrong in one way."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

LEROBOT = Path(__file__).resolve().parent / "data" / "lerobot"
VIDEO, IMAGES = LEROBOT / "video", LEROBOT / "images"
EXPECTED: dict[str, Any] = json.loads((LEROBOT / "expected.json").read_text())
DATA = "data/chunk-000/file-000.parquet"
MP4 = "videos/observation.images.wrist/chunk-000/file-000.mp4"


def _info(edit: Callable[[dict[str, Any]], object]) -> Callable[[Path], None]:
    def apply(root: Path) -> None:
        info = json.loads((root / "meta/info.json").read_text())
        edit(info)
        (root / "meta/info.json").write_text(json.dumps(info))

    return apply


def _truncate(name: str, keep: float) -> Callable[[Path], None]:
    def apply(root: Path) -> None:
        data = (root / name).read_bytes()
        (root / name).write_bytes(data[: int(len(data) * keep)])

    return apply


def _v21(root: Path) -> None:
    _info(lambda i: i.update(codebase_version="v2.1"))(root)
    (root / "meta/episodes.jsonl").write_text('{"episode_index": 0, "tasks": ["x"], "length": 12}\n')


def _backwards(root: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(root / DATA)
    stamps = table.column("timestamp").to_numpy().copy()
    stamps[[3, 4]] = stamps[[4, 3]]  # two frames of episode 0 swap times
    column = table.schema.get_field_index("timestamp")
    pq.write_table(table.set_column(column, "timestamp", pa.array(stamps)), root / DATA)


def _joint_action(info: dict[str, Any]) -> None:
    info["features"]["action"]["names"] = [f"joint_{k}.pos" for k in range(6)]


BROKEN: dict[str, Callable[[Path], None]] = {
    "no_info": lambda root: (root / "meta/info.json").unlink(),
    "v21": _v21,
    "future": _info(lambda i: i.update(codebase_version="v4.0")),
    "no_action": _info(lambda i: i["features"].pop("action")),
    "joint_action": _info(_joint_action),
    "seven_d_action": _info(lambda i: i["features"]["action"].update(shape=[7], names=None)),
    "truncated_parquet": _truncate(DATA, 0.5),
    "truncated_mp4": _truncate(MP4, 0.6),
    "no_mp4": lambda root: (root / MP4).unlink(),
    "timestamps_backwards": _backwards,
}


def broken(kind: str, out: Path, source: Path = VIDEO) -> Path:
    """A copy of a LeRobot-written dataset at `out`, broken as BROKEN[kind] says."""
    shutil.copytree(source, out)
    BROKEN[kind](out)
    return out
