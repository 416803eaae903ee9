"""Reading a shard back: its manifest (checked against the files it lists) and its Parquet table."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import pyarrow as pa
import pyarrow.parquet as pq

from demotape.robot.task.load import Task

from .errors import DatasetError
from .task import entry_task, manifest_task

MANIFEST = "manifest.json"
KIND = "demotape.shard"
READABLE_VERSIONS = (1,)
# A manifest's record of its writing, not of its rows: left out of `Shard.content_sha256`.
PROVENANCE_KEYS = ("created_at", "command", "config", "demotape_version")


class ShardFile(NamedTuple):
    """One Parquet file of a shard, as the manifest lists it."""

    name: str  # a plain file name in the shard directory
    rows: int
    bytes: int  # its size [bytes]
    sha256: str  # hex digest of its bytes


@dataclass(frozen=True)
class ShardManifest:
    """A shard's manifest.json (docs/dataset.md, "manifest.json", says what each key holds).

    The slicer builds one and writes `to_dict()`; `Shard.meta` is the one read back. Nested entries stay as
    stored (plain JSON values). Keys manifests gained later (`task`, `corrections`, `scenes`, `extends`,
    `sensors`) are None where a manifest lacks them and are left out of `to_dict()` then, so every manifest reads
    and writes back unchanged, its keys in their written order.

    Attributes:
        format_version: the manifest's format version (`READABLE_VERSIONS` are read).
        kind: always `KIND`, "demotape.shard".
        name: the shard's name, e.g. cup-16.
        created_at: when it was written (UTC, ISO 8601 with Z).
        demotape_version: the demotape that wrote it.
        command: the command line that sliced it.
        config: the `SliceConfig` it was sliced with, as plain values.
        demo_minutes: its length on the demo clock [min] (an extended shard: the base's plus the new rows').
        frames: its rows, all files together.
        frames_train: ... of them in the training split.
        frames_val: ... of them in the validation split.
        recorded_seconds: the record-button-on time inside its range [s].
        dropped: why demo frames were left out, reason -> count.
        image: `encoding`, `width`, `height` [px] of its images.
        twist: the twist columns' `columns`, `frame`, `units`, `mean`, `std` [m/s, rad/s], `computed_over`.
        split: `seed`, `val_fraction`, `train_demos` and `val_demos` ([session id, demo index] each).
        sources: per input: `path`, `kind`, `sha256`, `session_id`, `topics`, `start_ns`, `end_ns`,
            `used_range_ns` [ns], `frames_used`, `edits`.
        files: its Parquet files, in row order (empty until the writer lists them).
        task: the task of its sessions (`name`, `digest`, `source`, `spec`); None: sliced before shards
            recorded one (the cup task).
        corrections: operator corrections among its rows: `frames`, `recorded_seconds` [s]; None: sliced
            before corrections.
        scenes: the scene each demo showed, in row order (shards of varied sessions only).
        extends: the shard it extends (`name`, `path`, `manifest_sha256`; `slice --extend` only).
        sensors: its columns for sensors beyond the wrist camera (`cameras`, `wrench`, `gripper`;
            docs/dataset.md, "Sensors"); None: its sessions had none.
        extra: keys this demotape does not know (a later writer's), kept so they are written back.
    """

    format_version: int
    kind: str
    name: str
    created_at: str
    demotape_version: str
    command: list[str]
    config: dict[str, Any]
    demo_minutes: float
    frames: int
    frames_train: int
    frames_val: int
    recorded_seconds: float
    dropped: dict[str, int]
    image: dict[str, Any]
    twist: dict[str, Any]
    split: dict[str, Any]
    sources: list[dict[str, Any]]
    files: tuple[ShardFile, ...] = ()
    task: dict[str, Any] | None = None
    corrections: dict[str, Any] | None = None
    scenes: list[dict[str, Any]] | None = None
    extends: dict[str, Any] | None = None
    sensors: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any]) -> ShardManifest:
        """A manifest from its stored layout (`json.loads` of manifest.json).

        Raises:
            DatasetError: a key every manifest has is missing.
        """
        missing = [key for key in (*_KEYS, "files") if key not in raw and key not in _LATER]
        if missing:
            raise DatasetError(f"the manifest lacks {', '.join(map(repr, missing))}: tampered or truncated")
        files = tuple(
            ShardFile(name=f["name"], rows=f["rows"], bytes=f["bytes"], sha256=f["sha256"]) for f in raw["files"]
        )
        extra = {k: v for k, v in raw.items() if k not in _KEYS and k != "files"}
        return cls(**{k: raw[k] for k in _KEYS if k in raw}, files=files, extra=extra)

    def to_dict(self) -> dict[str, Any]:
        """The stored layout, keys in the order the slicer writes them, `files` last (nested values shared)."""
        out = {k: getattr(self, k) for k in _KEYS if k not in _LATER or getattr(self, k) is not None}
        return {**out, **self.extra, "files": [f._asdict() for f in self.files]}

    @property
    def twist_mean(self) -> tuple[float, ...]:
        """The twist columns' mean over the training rows [m/s, rad/s]."""
        return tuple(float(v) for v in self.twist["mean"])

    @property
    def twist_std(self) -> tuple[float, ...]:
        """The twist columns' standard deviation over the training rows [m/s, rad/s]."""
        return tuple(float(v) for v in self.twist["std"])

    @property
    def demos(self) -> int:
        """Its demos, both splits."""
        return len(self.split["train_demos"]) + len(self.split["val_demos"])


# The stored keys but `files`, in their written order; `_LATER` are the ones a manifest may lack.
_KEYS = (
    "format_version",
    "kind",
    "name",
    "created_at",
    "demotape_version",
    "command",
    "config",
    "task",
    "demo_minutes",
    "frames",
    "frames_train",
    "frames_val",
    "recorded_seconds",
    "corrections",
    "dropped",
    "image",
    "twist",
    "sensors",
    "split",
    "sources",
    "scenes",
    "extends",
)
_LATER = ("task", "corrections", "scenes", "extends", "sensors")


def _check_structure(manifest: dict[str, Any], path: Path) -> None:
    """The keys and types every reader relies on; a tampered manifest fails here with one line."""
    for key in ("files", "twist", "frames"):
        if key not in manifest:
            raise DatasetError(f"{path} lacks {key!r}: tampered or truncated")
    files, twist, frames = manifest["files"], manifest["twist"], manifest["frames"]
    if not isinstance(frames, int) or frames < 0:
        raise DatasetError(f"{path}: 'frames' must be a count, got {frames!r}: tampered?")
    if not isinstance(files, list):
        raise DatasetError(f"{path}: 'files' must be a list, got {type(files).__name__}: tampered?")
    for k, entry in enumerate(files):
        if not (
            isinstance(entry, dict)
            and isinstance(entry.get("name"), str)
            and Path(entry["name"]).name == entry["name"]  # a plain name: nothing outside the shard is read
            and entry["name"] not in ("", ".", "..")
            and isinstance(entry.get("rows"), int)
            and isinstance(entry.get("bytes"), int)
            and isinstance(entry.get("sha256"), str)
        ):
            raise DatasetError(f"{path}: files[{k}] needs a plain name, rows, bytes and sha256: tampered?")
    for key in ("mean", "std"):
        values = twist.get(key) if isinstance(twist, dict) else None
        if not (
            isinstance(values, list)
            and len(values) == 6
            and all(isinstance(v, int | float) and math.isfinite(v) for v in values)
        ):
            raise DatasetError(f"{path}: twist {key} must be 6 finite numbers, got {values!r}: tampered?")
    if any(v <= 0 for v in twist["std"]):
        raise DatasetError(f"{path}: twist std must be positive, got {twist['std']}: tampered?")


class Shard:
    """A shard directory written by `demotape slice`.

    Args:
        path: the shard directory (holding manifest.json and part-*.parquet).
        verify: check every file's size and sha256 against the manifest (reads the files once).

    Attributes:
        path: the shard directory.
        meta: its manifest, typed.
        manifest: the same manifest as stored, a plain dict (what `content_sha256` hashes).
        task_entry: the manifest's `task` entry (the cup task's for manifests without one).

    Raises:
        DatasetError: not a shard, an unknown format version, or files that do not match the manifest.
    """

    def __init__(self, path: str | Path, verify: bool = False) -> None:
        self.path = Path(path)
        manifest_path = self.path / MANIFEST
        if not self.path.is_dir():
            raise DatasetError(f"no such shard directory: {self.path}")
        try:
            self.manifest: dict[str, Any] = json.loads(manifest_path.read_text())
        except FileNotFoundError:
            raise DatasetError(f"{self.path} is not a shard: no {MANIFEST}") from None
        except (ValueError, UnicodeDecodeError) as err:
            raise DatasetError(f"{manifest_path} is not valid JSON: {err}") from None
        if not isinstance(self.manifest, dict):
            raise DatasetError(f"{manifest_path} is not a shard manifest (a JSON {type(self.manifest).__name__})")
        version = self.manifest.get("format_version")
        if self.manifest.get("kind") != KIND or version not in READABLE_VERSIONS:
            raise DatasetError(
                f"{manifest_path}: not a demotape shard manifest of a readable version "
                f"(kind {self.manifest.get('kind')!r}, format_version {version!r}; readable: {READABLE_VERSIONS})"
            )
        _check_structure(self.manifest, manifest_path)
        try:
            self.meta: ShardManifest = ShardManifest.from_dict(self.manifest)
            self.task_entry: dict[str, Any] = manifest_task(self.manifest)
        except DatasetError as err:
            raise DatasetError(f"{manifest_path}: {err}") from None
        self._task: Task | None = None
        if verify:
            self.verify()

    @property
    def manifest_sha256(self) -> str:
        """sha256 of manifest.json as stored (ties a model to the exact shard it was trained on)."""
        return hashlib.sha256((self.path / MANIFEST).read_bytes()).hexdigest()

    @property
    def content_sha256(self) -> str:
        """sha256 of the manifest without when, how and by which demotape it was written (`PROVENANCE_KEYS`):
        the rows' files, split, statistics, sources and task. A re-slice that wrote the same rows (say with
        another --minutes list beside it) keeps it where it changes `manifest_sha256`."""
        content = {k: v for k, v in self.manifest.items() if k not in PROVENANCE_KEYS}
        return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    def task(self) -> Task:
        """The task of the shard's sessions (the manifest's `task`; the cup task for shards sliced before shards
        recorded one), validated again.

        Raises:
            DatasetError: the stored spec is not a usable task.
        """
        if self._task is None:
            self._task = entry_task(self.task_entry, str(self.path / MANIFEST))
        return self._task

    @property
    def name(self) -> str:
        """The shard's name, e.g. cup-16."""
        return self.meta.name

    @property
    def files(self) -> list[Path]:
        """The Parquet files, in order."""
        return [self.path / f.name for f in self.meta.files]

    def verify(self) -> None:
        """Checks each listed file's size and sha256, and the total row count, against the manifest."""
        rows = 0
        for entry, path in zip(self.meta.files, self.files, strict=True):
            if not path.is_file():
                raise DatasetError(f"{self.path}: {entry.name} listed in the manifest is missing")
            h = hashlib.sha256()
            with open(path, "rb") as f:
                while block := f.read(1 << 20):
                    h.update(block)
            if path.stat().st_size != entry.bytes or h.hexdigest() != entry.sha256:
                raise DatasetError(f"{path} does not match its manifest entry (size or sha256): modified?")
            rows += int(entry.rows)
        if rows != self.meta.frames:
            raise DatasetError(f"{self.path}: files hold {rows} rows, the manifest says {self.meta.frames}")

    def table(self, columns: list[str] | None = None) -> pa.Table:
        """The shard's rows (all files concatenated), optionally only some columns."""
        try:
            tables = [pq.read_table(p, columns=columns) for p in self.files]
        except (OSError, pa.ArrowInvalid) as err:
            raise DatasetError(f"cannot read shard {self.path}: {err}") from None
        return pa.concat_tables(tables) if tables else pa.table({})

    def table_columns(self) -> list[str]:
        """The column names its files hold (older shards lack some, e.g. `origin`)."""
        if not self.files:
            return []
        try:
            return list(pq.read_schema(self.files[0]).names)
        except (OSError, pa.ArrowInvalid) as err:
            raise DatasetError(f"cannot read shard {self.path}: {err}") from None

    def summary(self) -> dict[str, Any]:
        """What `demotape dataset info` shows (`sensors` only where the manifest has them)."""
        m = self.meta
        return {
            "name": self.name,
            "path": str(self.path),
            "format_version": m.format_version,
            "task": {k: self.task_entry.get(k) for k in ("name", "digest", "source")},
            "demo_minutes": m.demo_minutes,
            "frames": m.frames,
            "frames_train": m.frames_train,
            "frames_val": m.frames_val,
            "recorded_seconds": m.recorded_seconds,
            "dropped": m.dropped,
            "demos_train": len(m.split.get("train_demos", [])),
            "demos_val": len(m.split.get("val_demos", [])),
            "image": m.image,
            "twist_mean": m.twist.get("mean"),
            "twist_std": m.twist.get("std"),
            "sources": [{k: s.get(k) for k in ("path", "kind", "session_id", "frames_used")} for s in m.sources],
            "files": len(m.files),
            "bytes": sum(int(f.bytes) for f in m.files),
            "created_at": m.created_at,
            "command": m.command,
            **({"sensors": m.sensors} if m.sensors is not None else {}),
        }
