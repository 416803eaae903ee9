"""`demotape dataset export SHARD --to lerobot`: a shard as a LeRobotDataset v3.0, written with pyarrow and PyAV.

One episode per demo (train demos first, then validation demos, each in demo-clock order, so LeRobot's
`splits` ranges say which is which), the frames the grid keeps (`_grid.py`), the camera as video or as
the recorded JPEG bytes. The directory is written as a hidden temporary beside its place, fsynced and
renamed. See docs/dataset.md, "LeRobot".
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq

from demotape._io import publish_dir
from demotape._version import __version__

from .._write import POSE_COLUMNS
from ..config import ExportConfig
from ..errors import DatasetError
from ..shard import Shard
from . import _spec as spec
from ._files import EpisodeFiles, decode_jpeg, features, frame_table, info_json, tasks_table
from ._grid import choose_fps, on_grid
from ._sensors import GRIPPER_NAME, OPENING_NAME, WRENCH_NAMES, ExportLayout, export_layout
from ._stats import episode_columns, image_sample, image_stats, sample_positions, vector_stats

I64 = npt.NDArray[np.int64]
Progress = Callable[[str, int, int], None]
RESAMPLING_RULE = (
    "one grid per demo from its first frame, slot k at k / fps; a slot keeps the frame captured nearest its time "
    "(within half a period; halfway goes to the later slot) and leaves the others out; fps is the highest integer "
    "rate at which every slot holds a frame; no frame is invented or repeated"
)


class LeRobotExportReport(NamedTuple):
    """What an export wrote and what it resampled.

    Attributes:
        path: the dataset directory.
        episodes: episodes written (one per demo).
        frames: frames written.
        fps: the dataset's frame rate [Hz].
        shard_frames: the shard's frames.
        left_out: shard frames no grid slot kept.
        max_offset_ms: the largest |capture time - timestamp| of a written frame [ms].
        seconds: the episodes' length, frames / fps [s].
        camera: "video (CODEC)" or "images (jpeg)".
        state: whether `observation.state` (the ee pose) was written.
        intervention: whether the `intervention` flag was written.
        cameras: the camera features written, the wrist camera's first.
        state_names: observation.state's component names (empty: none written).
        action_names: action's component names.
    """

    path: Path
    episodes: int
    frames: int
    fps: int
    shard_frames: int
    left_out: int
    max_offset_ms: float
    seconds: float
    camera: str
    state: bool
    intervention: bool
    cameras: tuple[str, ...] = (spec.IMAGE_KEY,)
    state_names: tuple[str, ...] = ()
    action_names: tuple[str, ...] = spec.ACTION_NAMES


class _Plan(NamedTuple):
    """The episodes: the shard rows each keeps on the grid, their offsets [ns], and each demo's identity."""

    fps: int
    rows: list[I64]
    offsets: list[I64]
    demos: list[tuple[str, int, str]]  # (session id, demo index, split)


def _plan(table: pa.Table, fps: int | None) -> _Plan:
    """Orders the demos (train, then val; each by demo clock) and puts each on the grid."""
    session = table.column("session_id").to_pylist()
    demo = table.column("demo_index").to_numpy()
    split = table.column("split").to_pylist()
    clock = table.column("demo_clock_ns").to_numpy()
    stamps = table.column("stamp_ns").to_numpy()
    groups: dict[tuple[str, int], list[int]] = {}
    for i, key in enumerate(zip(session, demo.tolist(), strict=True)):
        groups.setdefault(key, []).append(i)
    members = {k: np.asarray(v, np.int64)[np.argsort(stamps[v], kind="stable")] for k, v in groups.items()}
    order = sorted(members, key=lambda k: (split[members[k][0]] != "train", int(clock[members[k]].min()), k))
    rate = choose_fps([stamps[members[k]] for k in order], fps)
    grids = [on_grid(stamps[members[k]], rate) for k in order]
    return _Plan(
        rate,
        [members[k][g.keep] for k, g in zip(order, grids, strict=True)],
        [g.offset_ns for g in grids],
        [(k[0], k[1], split[members[k][0]]) for k in order],
    )


def _every_row_has_a_pose(table: pa.Table) -> bool:
    """observation.state is written only then: LeRobot has no missing values."""
    poses = np.stack([table.column(f"pose_{c}").to_numpy() for c in POSE_COLUMNS], axis=1)
    return bool(len(poses)) and bool(np.isfinite(poses).all())


def _stats(frames: pa.Table, samples: dict[str, list[npt.NDArray[np.uint8]]], feats: dict[str, Any]) -> dict[str, Any]:
    """Each feature's stats over these frames (each camera's over its sampled frames)."""
    out: dict[str, Any] = {}
    for key, feature in feats.items():
        if spec.is_visual(feature):
            out[key] = image_stats(samples[key])
            continue
        column = frames.column(key).combine_chunks()
        flat = column.flatten() if pa.types.is_fixed_size_list(column.type) else column
        out[key] = vector_stats(np.asarray(flat.to_numpy(zero_copy_only=False), np.float64).reshape(len(frames), -1))
    return out


def _camera(files: EpisodeFiles, key: str, jpegs: list[bytes], images: bool) -> list[npt.NDArray[np.uint8]]:
    """Encodes an episode's frames of camera `key` (video) and returns the sampled ones for the stats (RGB,
    strided)."""
    picks = set(sample_positions(len(jpegs)).tolist())
    samples = []
    for k, jpeg in enumerate(jpegs):
        if images and k not in picks:
            continue  # the JPEG bytes are stored as they are: decode only the samples
        bgr = decode_jpeg(jpeg)
        if not images:
            files.add_video_frame(key, bgr)
        if k in picks:
            samples.append(image_sample(bgr[..., ::-1]))
    return samples


def _write_episodes(
    tmp: Path,
    table: pa.Table,
    plan: _Plan,
    layout: ExportLayout,
    feats: dict[str, Any],
    config: ExportConfig,
    task: str,
    progress: Progress | None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The data and video files; returns the meta/episodes rows and the dataset's stats."""
    files = EpisodeFiles(tmp, feats, plan.fps, config.vcodec, config.crf)
    episodes: list[dict[str, Any]] = []
    tables: list[pa.Table] = []
    all_samples: dict[str, list[npt.NDArray[np.uint8]]] = {c.key: [] for c in layout.cameras}
    start = 0
    for e, rows in enumerate(plan.rows):
        if progress:
            progress("exporting", e, len(plan.rows))
        frames = frame_table(table, rows, e, start, feats, plan.fps, layout)
        samples = {
            c.key: _camera(files, c.key, table.column(c.column).take(pa.array(rows)).to_pylist(), config.images)
            for c in layout.cameras
        }
        where = files.add_episode(frames)
        numbers = frames.drop_columns([c.key for c in layout.cameras if c.key in frames.column_names])
        tables.append(numbers)
        for key, picked in samples.items():
            all_samples[key] += picked
        episodes.append(
            {
                "episode_index": e,
                "tasks": [task],
                "length": len(rows),
                **where,
                "dataset_from_index": start,
                "dataset_to_index": start + len(rows),
                "stats": _stats(numbers, samples, feats),
            }
        )
        start += len(rows)
    files.close()
    if progress:
        progress("exporting", len(plan.rows), len(plan.rows))
    return episodes, _stats(pa.concat_tables(tables), all_samples, feats)


def _splits(plan: _Plan) -> dict[str, str]:
    """LeRobot's `splits`: episode ranges "start:end" (train first, then val)."""
    train = sum(1 for d in plan.demos if d[2] == "train")
    out = {"train": f"0:{train}"} if train else {}
    if train < len(plan.demos):
        out["val"] = f"{train}:{len(plan.demos)}"
    return out


def _write_meta(
    tmp: Path, plan: _Plan, feats: dict[str, Any], episodes: list[dict[str, Any]], stats: dict[str, Any], task: str
) -> None:
    """meta/info.json, stats.json, tasks.parquet and episodes/."""
    frames = sum(e["length"] for e in episodes)
    info = info_json(plan.fps, feats, len(episodes), frames, _splits(plan), tasks=1)
    (tmp / spec.INFO).write_text(json.dumps(info, indent=4) + "\n")
    (tmp / spec.STATS).write_text(json.dumps(stats, indent=4) + "\n")
    pq.write_table(tasks_table([task]), tmp / spec.TASKS)
    columns: dict[str, list[Any]] = {k: [e[k] for e in episodes] for k in episodes[0] if k != "stats"}
    columns.update(episode_columns([e["stats"] for e in episodes]))
    columns["meta/episodes/chunk_index"] = [0] * len(episodes)
    columns["meta/episodes/file_index"] = [0] * len(episodes)
    path = tmp / spec.EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(columns), path)


def _vector_records(layout: ExportLayout) -> dict[str, Any]:
    """meta/demotape.json's `action` and `state` (what each component is), and `sensors` where the shard has
    any: the manifest's entry, each camera with its feature key."""
    action: dict[str, Any] = {"key": spec.ACTION_KEY, "names": [p.name for p in layout.action], "frame": "tool0"}
    action["units"] = "m/s, rad/s"
    if GRIPPER_NAME in action["names"]:
        action["gripper"] = "the gripper command, 0 open to 1 closed"
    names = [p.name for p in layout.state]
    state: dict[str, Any] | None = {"key": spec.STATE_KEY, "names": names} if names else None
    if state is not None and "x" in names:
        state.update(frame="base", quaternion="x, y, z, w")
    if state is not None and WRENCH_NAMES[0] in names:
        state.update(wrench_frame="tool0", wrench_units="N, N m")
    if state is not None and OPENING_NAME in names:
        state["gripper_opening_units"] = "m"
    out: dict[str, Any] = {"action": action, "state": state}
    if layout.sensors is not None:
        keys = {c.name: c.key for c in layout.cameras}
        cameras = [{**c, "key": keys.get(c.get("name"))} for c in layout.sensors.get("cameras") or []]
        out["sensors"] = {**layout.sensors, "cameras": cameras}
    return out


def _demotape_json(
    config: ExportConfig, shard: Shard, table: pa.Table, plan: _Plan, report: LeRobotExportReport, layout: ExportLayout
) -> dict[str, Any]:
    """meta/demotape.json: where the dataset came from, what each feature means, what was resampled."""
    stamps = table.column("stamp_ns").to_numpy()
    return {
        "format_version": spec.DEMOTAPE_FORMAT_VERSION,
        "kind": "demotape.lerobot_export",
        "created_at": datetime.now(UTC).isoformat().replace("+00:00", "Z"),
        "demotape_version": __version__,
        "config": {k: str(v) if isinstance(v, Path) else v for k, v in config.__dict__.items()},
        "shard": {
            "name": shard.name,
            "path": str(shard.path),
            "manifest_sha256": shard.manifest_sha256,
            "content_sha256": shard.content_sha256,
        },
        "task": shard.task_entry,
        **_vector_records(layout),
        "resampling": {
            "rule": RESAMPLING_RULE,
            "fps": plan.fps,
            "shard_frames": report.shard_frames,
            "frames": report.frames,
            "left_out": report.left_out,
            "max_offset_ms": report.max_offset_ms,
        },
        "episodes": [
            {
                "episode_index": e,
                "session_id": session,
                "demo_index": demo,
                "split": split,
                "frames": len(rows),
                "stamp_ns": stamps[rows].tolist(),  # each frame's capture time, session clock [ns]
                **_camera_stamps(table, layout, rows),
            }
            for e, ((session, demo, split), rows) in enumerate(zip(plan.demos, plan.rows, strict=True))
        ],
    }


def _camera_stamps(table: pa.Table, layout: ExportLayout, rows: I64) -> dict[str, Any]:
    """An episode's `camera_stamp_ns`: each other camera's frame capture times [ns] (none without cameras)."""
    named = [c for c in layout.cameras if c.stamp_column is not None]
    if not named:
        return {}
    return {"camera_stamp_ns": {c.name: table.column(c.stamp_column).to_numpy()[rows].tolist() for c in named}}


def _publish(tmp: Path, final: Path, force: bool) -> None:
    """fsyncs every file of `tmp` and renames it to `final` (replacing it only with `force`)."""
    if final.exists() and not force:
        raise DatasetError(f"{final} exists; pass --force to replace it")
    publish_dir(tmp, final)


def export_lerobot(config: ExportConfig, progress: Progress | None = None) -> LeRobotExportReport:
    """Writes the shard `config.shard` as a LeRobotDataset v3.0 in `config.out_dir` (docs/dataset.md).

    Args:
        config: what to export and how.
        progress: called as progress(stage, done, total).

    Returns:
        What was written and what was resampled.

    Raises:
        DatasetError: the shard cannot be read or has no frames, the output exists without `force`, or
            `config.fps` leaves grid slots without a frame.
    """
    final = config.out_dir
    if final.exists() and not config.force:
        raise DatasetError(f"{final} exists; pass --force to replace it")
    shard = Shard(config.shard, verify=True)
    table = shard.table()
    if table.num_rows == 0:
        raise DatasetError(f"{shard.path} has no frames to export")
    plan = _plan(table, config.fps)
    layout = export_layout(shard.manifest.get("sensors"), _every_row_has_a_pose(table), table.column_names)
    _refuse_missing_values(shard, table, layout)
    sizes = {c.key: _size(table.column(c.column)[0].as_py()) for c in layout.cameras}
    intervention = "origin" in table.column_names
    feats = features(config.images, layout, sizes, intervention, plan.fps, config.vcodec, config.crf)
    task = config.task or str(shard.meta.config.get("name") or shard.name)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    except OSError as err:
        raise DatasetError(f"cannot write beside {final}: {err.strerror}") from None
    try:
        (tmp / "meta").mkdir()
        episodes, stats = _write_episodes(tmp, table, plan, layout, feats, config, task, progress)
        _write_meta(tmp, plan, feats, episodes, stats, task)
        report = _report(final, table, plan, feats, config, layout)
        record = _demotape_json(config, shard, table, plan, report, layout)
        (tmp / spec.DEMOTAPE).write_text(json.dumps(record, indent=2) + "\n")
        _publish(tmp, final, config.force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return report


def _size(jpeg: bytes | None) -> tuple[int, int]:
    """A camera's (height, width) [px], from its first frame."""
    if jpeg is None:
        raise DatasetError("a shard image is missing (null): tampered shard?")
    height, width = decode_jpeg(jpeg).shape[:2]
    return int(height), int(width)


def _refuse_missing_values(shard: Shard, table: pa.Table, layout: ExportLayout) -> None:
    """LeRobot has no missing values: a camera frame or a state or action value a row lacks is refused.

    Raises:
        DatasetError: naming the column and how many rows lack it.
    """
    for camera in layout.cameras:
        nulls = table.column(camera.column).null_count
        if nulls:
            raise DatasetError(f"{shard.path}: {camera.column} has no frame in {nulls} rows; LeRobot needs one in each")
    for part in (*layout.state, *layout.action):
        values = table.column(part.column).to_numpy(zero_copy_only=False)
        bad = int((~np.isfinite(np.asarray(values, np.float64))).sum())
        if bad:
            raise DatasetError(f"{shard.path}: {part.column} has no value in {bad} rows; LeRobot has no missing values")


def _report(
    final: Path, table: pa.Table, plan: _Plan, feats: dict[str, Any], config: ExportConfig, layout: ExportLayout
) -> LeRobotExportReport:
    frames = sum(len(r) for r in plan.rows)
    offsets = np.concatenate(plan.offsets) if plan.offsets else np.zeros(0, np.int64)
    return LeRobotExportReport(
        path=final,
        episodes=len(plan.rows),
        frames=frames,
        fps=plan.fps,
        shard_frames=table.num_rows,
        left_out=table.num_rows - frames,
        max_offset_ms=float(np.abs(offsets).max()) / 1e6 if len(offsets) else 0.0,
        seconds=frames / plan.fps,
        camera="images (jpeg)" if config.images else f"video ({feats[spec.IMAGE_KEY]['info']['video.codec']})",
        state=spec.STATE_KEY in feats,
        intervention=spec.INTERVENTION_KEY in feats,
        cameras=tuple(c.key for c in layout.cameras),
        state_names=tuple(p.name for p in layout.state),
        action_names=tuple(p.name for p in layout.action),
    )
