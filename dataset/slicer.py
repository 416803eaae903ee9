"""`demotape slice`: nested training shards "the first M minutes of demonstration" (the paper's Table I).

See docs/dataset.md for the demo-clock semantics.
"""

from __future__ import annotations

import hashlib
import math
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa

from demotape._version import __version__
from demotape.recorder.demos import demo_intervals
from demotape.recorder.edits import apply_edits, removed_before, removed_intervals

from . import _select
from . import _sensor_columns as sensor_columns
from ._extend import extend_shard
from ._inputs import InputData, read_input
from ._write import POSE_COLUMNS, SCHEMA, TWIST_COLUMNS, remove_stale_temporaries, twist_stats, write_shard
from .config import SliceConfig
from .errors import DatasetError
from .lerobot._input import read_lerobot
from .lerobot._read import is_lerobot
from .shard import KIND, ShardManifest
from .task import refuse_mixed, task_entry

FORMAT_VERSION = 1
ORIGIN_DEMO, ORIGIN_CORRECTION = "demo", "correction"
MAX_TWIST_AGE_NS = 100_000_000  # the twist in force at an image is at most 100 ms older than it
DEFAULT_PERIOD_NS = round(1e9 / 30)


def twist_in_force(image_stamps: np.ndarray, twist_stamps: np.ndarray) -> np.ndarray:
    """Per image (stamps [ns]): the index of the twist in force at its capture, the latest at or before it and
    at most MAX_TWIST_AGE_NS older; -1 where there is none. The slicer's rule, which replay applies too so
    that a policy is compared with the labels it was trained on."""
    return _select.pair(image_stamps, twist_stamps, MAX_TWIST_AGE_NS)


class ShardSummary(NamedTuple):
    """One row of the Table I analog."""

    name: str
    path: Path
    demo_minutes: float
    images: int
    train_images: int
    val_images: int
    demos: int
    recorded_s: float
    dropped: dict[str, int]


@dataclass
class _Frames:
    """The candidate frames of all inputs, in demo-clock order (one entry per demo frame)."""

    source: np.ndarray  # input index
    index: np.ndarray  # image index within the input
    clock: np.ndarray  # demo clock [ns]
    demo: np.ndarray  # demo index within the session
    step: np.ndarray  # recorded time the frame stands for [ns]
    keep: np.ndarray  # kept by --fps
    twist: np.ndarray  # paired twist index, -1 if none
    pose: np.ndarray  # paired pose index, -1 if none
    drop: list[str | None]  # why the frame is dropped, None if used


def _read(path: Path, config: SliceConfig) -> InputData:
    """One input: a LeRobot dataset directory, else a session, a bare ROS 2 MCAP or a rosbag2 directory."""
    if is_lerobot(path):
        return read_lerobot(path, config.lerobot_image, config.lerobot_action)
    return read_input(path, config.image_topic, config.twist_topic)


def _is_correction(inputs: list[InputData], source: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Per frame (input, image index): whether it is an operator's correction."""
    out = np.zeros(len(source), dtype=bool)
    for s, d in enumerate(inputs):
        mine = source == s
        out[mine] = d.is_correction(index[mine])
    return out


def _period(stamps: np.ndarray) -> int:
    return int(np.median(np.diff(stamps))) if len(stamps) > 1 else DEFAULT_PERIOD_NS


def _edited_demos(d: InputData, config: SliceConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per image: its demo after the input's edits (-1: not a demo frame); and the session-clock stretches
    [a, b) [ns] the edits take out, clipped to the input."""
    none = np.zeros(0, dtype=np.int64)
    if d.button_stamps is None or d.button_on is None:
        return _select.demo_index_from_gaps(d.image_stamps, round(config.demo_gap_s * 1e9)), none, none
    demo = _select.demo_index_from_button(d.image_stamps, d.button_stamps, d.button_on)
    if d.edits is None:
        return demo, none, none
    edits = d.edits.state()
    starts, ends = demo_intervals(d.button_stamps, d.button_on, d.end_ns)
    a, b = removed_intervals(starts, ends, edits)
    a, b = np.clip(a, d.start_ns, d.end_ns), np.clip(b, d.start_ns, d.end_ns)
    return apply_edits(d.image_stamps, demo, starts, edits), a, b


def _demo_frames(inputs: list[InputData], config: SliceConfig) -> _Frames:
    starts = [d.start_ns for d in inputs]
    edited = [_edited_demos(d, config) for d in inputs]
    removed = [int(np.sum(b - a)) for _, a, b in edited]
    ends = [d.end_ns for d in inputs]
    offsets = _select.demo_clock_offsets(starts, ends, round(config.max_gap_s * 1e9), removed)
    parts: list[tuple[Any, ...]] = []
    for i, d in enumerate(inputs):
        demo, cut_a, cut_b = edited[i]
        if not config.corrections and d.corrections is not None:
            demo = np.where(d.corrections, -1, demo)  # flagged frames are left out like deploy sessions
        idx = np.flatnonzero(demo >= 0)
        stamps = d.image_stamps[idx]
        _, step = _select.recorded_time_ns(stamps, demo[idx], _period(d.image_stamps))
        twist = twist_in_force(stamps, d.twist_stamps)
        pose = _select.pair(stamps, d.pose_stamps, MAX_TWIST_AGE_NS) if len(d.pose_stamps) else np.full(len(idx), -1)
        drop: list[str | None] = []
        previous = None
        for k, j in enumerate(idx):
            t = int(d.image_stamps[j])
            if t == previous:
                drop.append("duplicate_stamp")
            elif d.images[j] is None:
                drop.append("bad_image")
            elif twist[k] < 0:
                drop.append("no_twist")
            elif not np.all(np.isfinite(d.twists[twist[k]])):
                drop.append("nonfinite_twist")
            else:
                drop.append(None)
            previous = t
        # Dropped demos and trimmed-off parts do not count on the demo clock.
        clock = offsets[i] + (stamps - starts[i]) - removed_before(stamps, cut_a, cut_b)
        parts.append((np.full(len(idx), i), idx, clock, demo[idx], step, twist, pose, drop))
    source, index, clock, demo, step, twist, pose = (np.concatenate([p[k] for p in parts]) for k in range(7))
    drops = [x for p in parts for x in p[7]]
    recorded = np.cumsum(step) - step
    keep = _select.fps_keep(recorded, config.fps)
    return _Frames(source, index, clock, demo, step, keep, twist, pose, drops)


def _table(inputs: list[InputData], frames: _Frames, rows: np.ndarray, split: list[str]) -> pa.Table:
    src, idx = frames.source[rows], frames.index[rows]
    twists = np.zeros((len(rows), 6))
    poses = np.full((len(rows), 7), np.nan)
    for s, d in enumerate(inputs):
        mine = src == s
        twists[mine] = d.twists[frames.twist[rows][mine]]
        has_pose = mine & (frames.pose[rows] >= 0)
        poses[has_pose] = d.poses[frames.pose[rows][has_pose]]
    columns: dict[str, Any] = {
        "stamp_ns": [int(inputs[s].image_stamps[j]) for s, j in zip(src, idx, strict=True)],
        "demo_clock_ns": frames.clock[rows],
        "session_id": [inputs[s].session_id for s in src],
        "demo_index": frames.demo[rows].astype(np.int32),
        "split": split,
        "origin": [ORIGIN_CORRECTION if c else ORIGIN_DEMO for c in _is_correction(inputs, src, idx)],
        "image": [inputs[s].images[j] for s, j in zip(src, idx, strict=True)],
    }
    for c, name in enumerate(TWIST_COLUMNS):
        columns[name] = twists[:, c].astype(np.float32)
    for c, name in enumerate(POSE_COLUMNS):
        columns[f"pose_{name}"] = poses[:, c].astype(np.float32)
    extra = sensor_columns.table_columns(inputs, src, idx)  # none for inputs without sensors: SCHEMA as before
    schema = pa.schema([*SCHEMA, *(pa.field(k, v.type) for k, v in extra.items())])
    return pa.table(columns | extra, schema=schema)


def _source_entry(d: InputData, frames: _Frames, rows: np.ndarray, s: int) -> dict[str, Any]:
    used = frames.index[rows][frames.source[rows] == s]
    stamps = d.image_stamps[used]
    return {
        "path": str(d.path),
        "kind": d.kind,
        "sha256": d.sha256,
        "session_id": d.session_id,
        "topics": {
            "image": d.image_topic,
            "twist": d.twist_topic,
            "pose": d.pose_topic,
            "button": d.button_topic,
        },
        "start_ns": d.start_ns,
        "end_ns": d.end_ns,
        "used_range_ns": [int(stamps.min()), int(stamps.max())] if len(stamps) else None,
        "frames_used": len(stamps),
        "edits": _edits_entry(d),
    }


def _edits_entry(d: InputData) -> dict[str, Any] | None:
    """The demo edits applied to an input, whole (so the shard can be rebuilt from the sessions and these)."""
    if d.edits is None or d.edits.path is None:
        return None
    return {
        "sidecar": str(d.edits.path),
        "sha256": hashlib.sha256(d.edits.path.read_bytes()).hexdigest(),
        **d.edits.state().to_dict(),
        "log": [e.to_dict() for e in d.edits.edits],
    }


def _demo_content(inputs: list[InputData], frames: _Frames) -> dict[tuple[str, int], str]:
    """What each demo is, independent of random session ids: its input's position in the inputs, its
    first frame's offset from the input's start [ns] and its frame count (of all its frames, so a demo
    reads the same in every shard that holds part of it)."""
    out: dict[tuple[str, int], str] = {}
    for s, d in enumerate(inputs):
        mine = frames.source == s
        for k in np.unique(frames.demo[mine]):
            idx = frames.index[mine & (frames.demo == k)]
            out[(d.session_id, int(k))] = f"{s}:{int(d.image_stamps[idx.min()]) - d.start_ns}:{len(idx)}"
    return out


class _Selection(NamedTuple):
    """The frames a shard of M minutes holds (indices into `_Frames`)."""

    in_range: np.ndarray  # per frame: before M on the demo clock
    rows: np.ndarray  # the frames used, in demo-clock order
    dropped: dict[str, int]  # frames in range and kept by --fps but left out, by reason (sorted)


def _select_rows(frames: _Frames, minutes: float) -> _Selection:
    """The frames of the first `minutes` of demonstration (all of them for inf), and why others are left out."""
    in_range = frames.clock < (round(minutes * 60e9) if math.isfinite(minutes) else np.iinfo(np.int64).max)
    considered = in_range & frames.keep
    used = considered & np.array([r is None for r in frames.drop], dtype=bool)
    dropped = Counter(r for r, c in zip(frames.drop, considered, strict=True) if c and r is not None)
    return _Selection(in_range, np.flatnonzero(used), dict(sorted(dropped.items())))


def _split_demos(
    config: SliceConfig,
    inputs: list[InputData],
    frames: _Frames,
    rows: np.ndarray,
    content: dict[tuple[str, int], str],
) -> tuple[list[tuple[str, int]], set[tuple[str, int]], list[str]]:
    """The shard's demos (sorted keys), those held out for validation, and each row's split."""
    keys = sorted({(inputs[s].session_id, int(k)) for s, k in zip(frames.source[rows], frames.demo[rows], strict=True)})
    val = _select.val_demos(keys, config.val_fraction, config.seed, content)
    split = [
        "val" if (inputs[s].session_id, int(k)) in val else "train"
        for s, k in zip(frames.source[rows], frames.demo[rows], strict=True)
    ]
    return keys, val, split


def _corrections_entry(inputs: list[InputData], frames: _Frames, selection: _Selection) -> dict[str, Any]:
    """The manifest's `corrections`: the shard's correction frames and the recorded time they stand for [s]."""
    correction = _is_correction(inputs, frames.source, frames.index)
    return {
        "frames": int(correction[selection.rows].sum()),
        "recorded_seconds": float(frames.step[selection.in_range & correction].sum()) / 1e9,
    }


def _twist_entry(table: pa.Table) -> dict[str, Any]:
    """The manifest's `twist`: its columns, frame, units and training-split stats."""
    mean, std = twist_stats(table)
    return {
        "columns": list(TWIST_COLUMNS),
        "frame": "end-effector",
        "units": "m/s, rad/s",
        "mean": mean.tolist(),
        "std": std.tolist(),
        "computed_over": "train",
    }


def _split_entry(config: SliceConfig, keys: list[tuple[str, int]], val: set[tuple[str, int]]) -> dict[str, Any]:
    """The manifest's `split`: how it was drawn and which demos went where."""
    return {
        "seed": config.seed,
        "val_fraction": config.val_fraction,
        "train_demos": [list(k) for k in keys if k not in val],
        "val_demos": [list(k) for k in sorted(val)],
    }


def _shard(
    config: SliceConfig,
    inputs: list[InputData],
    frames: _Frames,
    minutes: float,
    content: dict[tuple[str, int], str],
) -> tuple[pa.Table, ShardManifest]:
    """The table and manifest of shard `minutes` (its files listed when written)."""
    selection = _select_rows(frames, minutes)
    rows = selection.rows
    keys, val, split = _split_demos(config, inputs, frames, rows, content)
    table = _table(inputs, frames, rows, split)
    train = np.array([x == "train" for x in split], dtype=bool)
    first = next((im for im in table.column("image").to_pylist()[:1]), None)
    manifest = ShardManifest(
        format_version=FORMAT_VERSION,
        kind=KIND,
        name=config.shard_name(minutes),
        created_at=datetime.now(UTC).isoformat().replace("+00:00", "Z"),
        demotape_version=__version__,
        command=list(config.command),
        config=config.to_dict(),
        task=task_entry(inputs[0].task),
        demo_minutes=minutes,
        frames=len(rows),
        frames_train=int(train.sum()),
        frames_val=int((~train).sum()),
        recorded_seconds=float(frames.step[selection.in_range].sum()) / 1e9,
        corrections=_corrections_entry(inputs, frames, selection),
        dropped=selection.dropped,
        image={"encoding": "jpeg", **_image_size(first)},
        twist=_twist_entry(table),
        split=_split_entry(config, keys, val),
        sources=[_source_entry(d, frames, rows, s) for s, d in enumerate(inputs)],
        # Left out without varied sessions: a shard of unvaried sessions reads as before.
        scenes=_demo_scenes(inputs, frames, rows) if any(d.scenes for d in inputs) else None,
        extra={"sensors": sensors} if (sensors := sensor_columns.sensors_entry(inputs, table)) is not None else {},
    )
    return table, manifest


def _demo_scenes(inputs: list[InputData], frames: _Frames, rows: np.ndarray) -> list[dict[str, Any]]:
    """The scene each of the shard's demos showed (the teacher draws one per reposition, between demos): the
    one in force at the demo's first frame in the shard, in row order (a variation's `redraw_s` shows more
    within the demo: /scene has them); None for an input without /scene."""
    out: list[dict[str, Any]] = []
    seen: set[tuple[int, int]] = set()
    for s, j, k in zip(frames.source[rows], frames.index[rows], frames.demo[rows], strict=True):
        if (int(s), int(k)) in seen:
            continue
        seen.add((int(s), int(k)))
        d = inputs[int(s)]
        out.append({"session_id": d.session_id, "demo_index": int(k), "scene": d.scene_at(int(d.image_stamps[j]))})
    return out


def _image_size(jpeg: bytes | None) -> dict[str, int | None]:
    if jpeg is None:
        return {"width": None, "height": None}
    import cv2

    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    return (
        {"width": int(image.shape[1]), "height": int(image.shape[0])}
        if image is not None
        else {"width": None, "height": None}
    )


def _targets(config: SliceConfig) -> list[Path]:
    """The shard directories the slice writes; refuses ones that exist unless `force`."""
    targets = (
        [config.out_dir / config.name]
        if config.extend is not None
        else [config.out_dir / config.shard_name(m) for m in config.minutes]
    )
    existing = [str(t) for t in targets if t.exists()]
    if existing and not config.force:
        raise DatasetError(f"shard exists: {', '.join(existing)}; pass --force to replace")
    return targets


def _read_inputs(
    config: SliceConfig, progress: Callable[[str, int, int], None] | None, warn: Callable[[str], None]
) -> list[InputData]:
    """The inputs to slice, in session-clock order, their warnings passed on as read; deploy sessions left out
    under --no-corrections."""
    inputs: list[InputData] = []
    for k, path in enumerate(config.inputs):
        if progress:
            progress("reading", k, len(config.inputs))
        data = _read(Path(path), config)
        for line in data.warnings:
            warn(f"{path}: {line}")
        if inputs:  # at the first input of another task, before reading the rest
            refuse_mixed((str(inputs[0].path), inputs[0].task), (str(path), data.task))
        inputs.append(data)
    if not config.corrections:
        inputs = [d for d in inputs if d.session_kind != "deploy"]
        if not inputs:
            raise DatasetError("every input is a deploy session and --no-corrections leaves their corrections out")
    inputs.sort(key=lambda d: d.start_ns)
    sensor_columns.same_sensors(inputs)  # before anything is written
    return inputs


def _prepare_out_dir(out_dir: Path) -> None:
    """Creates the output directory and clears temporaries a crashed slice left in it."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"cannot create {out_dir}: {err.strerror}") from None
    remove_stale_temporaries(out_dir)


def _summary(target: Path, minutes: float, manifest: ShardManifest) -> ShardSummary:
    """The shard written at `target` as a row of the Table I analog."""
    return ShardSummary(
        name=target.name,
        path=target,
        demo_minutes=minutes,
        images=manifest.frames,
        train_images=manifest.frames_train,
        val_images=manifest.frames_val,
        demos=manifest.demos,
        recorded_s=manifest.recorded_seconds,
        dropped=manifest.dropped,
    )


def slice_sessions(
    config: SliceConfig,
    progress: Callable[[str, int, int], None] | None = None,
    warn: Callable[[str], None] = lambda line: print(f"warning: {line}", file=sys.stderr),
) -> list[ShardSummary]:
    """Builds the shards `NAME-M` for every M in `config.minutes` (see docs/dataset.md).

    Args:
        config: what to slice.
        progress: called as progress(stage, done, total).
        warn: receives one line per problem found in the inputs.

    Returns:
        One summary per shard, in `config.minutes` order.

    Raises:
        DatasetError: an input cannot be used, nothing usable remains, or a shard exists without `force`.
    """
    targets = _targets(config)
    inputs = _read_inputs(config, progress, warn)
    frames = _demo_frames(inputs, config)
    if not any(r is None for r in frames.drop):
        raise DatasetError("no usable demo frames in the inputs (no record-button-on frames with a paired twist)")
    _prepare_out_dir(config.out_dir)
    summaries = []
    content = _demo_content(inputs, frames)  # the same for every shard: a demo's key is all its frames
    plan = [(math.inf, targets[0])] if config.extend is not None else list(zip(config.minutes, targets, strict=True))
    for k, (minutes, target) in enumerate(plan):
        if progress:
            progress("writing", k, len(targets))
        if config.extend is not None:
            table, manifest = extend_shard(config, *_shard(config, inputs, frames, minutes, content))
            minutes = manifest.demo_minutes
        else:
            table, manifest = _shard(config, inputs, frames, minutes, content)
        if manifest.frames == 0:
            warn(f"shard {target.name} has no frames: the first demo frame comes later than {minutes:g} min")
        write_shard(target, table, manifest, config.force)
        summaries.append(_summary(target, minutes, manifest))
    if progress:
        progress("writing", len(targets), len(targets))
    return summaries
