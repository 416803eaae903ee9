"""Reading a LeRobotDataset v3.0 directory as a slice input, and describing one for `demotape info`.

Each episode is a demo; its frames' `timestamp`s are its clock. The episodes are laid end to end on one
clock from 0 (a frame period apart), so the demo clock of a LeRobot input is its recorded time: LeRobot keeps
no time between episodes. The camera comes as the JPEG bytes where the dataset stores JPEG images, else
decoded (video frames, PNG images) and JPEG-encoded once at quality 95, as raw ROS images are. See
docs/dataset.md, "LeRobot".
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import DatasetError
from . import _spec as spec
from ._sensors import GRIPPER_NAME
from ._video import decode

RAW_JPEG_QUALITY = 95  # as for raw ROS images (`_inputs.RAW_JPEG_QUALITY`)


def is_lerobot(path: Path) -> bool:
    """A directory with a `meta/` folder: a LeRobot dataset, or an attempt at one."""
    return path.is_dir() and (path / "meta").is_dir()


def load_info(path: Path) -> dict[str, Any]:
    """meta/info.json of a v3.0 dataset, checked for what the readers use.

    Raises:
        DatasetError: not a LeRobot dataset, a v2.x (or other) version, or an info.json without fps/features.
    """
    info_path = path / spec.INFO
    legacy = (path / "meta" / "episodes.jsonl").exists()
    if not info_path.is_file():
        raise DatasetError(f"{path} is not a LeRobot v3.0 dataset: no {spec.INFO}")
    try:
        info = json.loads(info_path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise DatasetError(f"{info_path} is not valid JSON: {err}") from None
    version = info.get("codebase_version") if isinstance(info, dict) else None
    if version != spec.CODEBASE_VERSION:
        if legacy or str(version).startswith("v2"):
            raise DatasetError(
                f"{path} is a LeRobot {version} dataset (meta/episodes.jsonl layout); convert it to v3.0 first "
                "with LeRobot's `python -m lerobot.scripts.convert_dataset_v21_to_v30`"
            )
        raise DatasetError(f"{info_path}: codebase_version {version!r}; readable: {spec.CODEBASE_VERSION}")
    fps, feats = info.get("fps"), info.get("features")
    if not (isinstance(fps, int) and fps > 0 and isinstance(feats, dict)):
        raise DatasetError(f"{info_path} needs an integer fps > 0 and a features dict: tampered?")
    for key, feature in feats.items():
        if not (isinstance(feature, dict) and isinstance(feature.get("dtype"), str) and "shape" in feature):
            raise DatasetError(f"{info_path}: feature {key!r} lacks a dtype or shape")
    return info


def _names(feature: dict[str, Any]) -> list[str] | None:
    """A feature's component names (LeRobot writes a list, older datasets a {"motors": [...]} dict)."""
    names = feature.get("names")
    if isinstance(names, dict):
        names = next(iter(names.values()), None)
    return [str(n) for n in names] if isinstance(names, list) else None


def _width(feature: dict[str, Any]) -> int | None:
    shape = feature.get("shape")
    return int(shape[0]) if isinstance(shape, list | tuple) and len(shape) == 1 else None


def choose_action(path: Path, feats: dict[str, Any], flag: str | None) -> tuple[str, list[int]]:
    """The feature holding the twist and the indices of (vx, vy, vz, wx, wy, wz) in it.

    Raises:
        DatasetError: no such feature, components that do not exist, or (without a flag) an action that is
            not 6-D with the twist's names.
    """
    key, _, parts = (flag or spec.ACTION_KEY).partition(":")
    listed = ", ".join(sorted(feats))
    if key not in feats:
        raise DatasetError(f"{path}: no feature {key!r} for the twist; features: {listed}")
    feature, width, names = feats[key], _width(feats[key]), _names(feats[key])
    hint = "say which components are (vx, vy, vz, wx, wy, wz) with --lerobot-action KEY:i,i,i,i,i,i"
    if parts:
        known = names or []
        picks = [p.strip() for p in parts.split(",")]
        idx = [int(p) if p.lstrip("-").isdigit() else known.index(p) if p in known else -1 for p in picks]
        if len(idx) != 6 or width is None or any(not 0 <= i < width for i in idx):
            raise DatasetError(f"{path}: --lerobot-action {flag!r} must pick 6 of {key}'s {width} components {names}")
        return key, idx
    with_gripper = [*spec.ACTION_NAMES, GRIPPER_NAME]  # a gripper export's action: the twist, then the gripper
    if flag is None and width == 7 and names == with_gripper and feature.get("dtype") in ("float32", "float64"):
        return key, list(range(6))
    if width != 6 or feature.get("dtype") not in ("float32", "float64"):
        what = f"{feature.get('dtype')} of shape {feature.get('shape')}"
        raise DatasetError(f"{path}: {key} is {what}, not a 6-D twist; {hint}")
    if flag is None and names != list(spec.ACTION_NAMES):
        raise DatasetError(
            f"{path}: its action (names {names}) is not a twist named {', '.join(spec.ACTION_NAMES)}; "
            f"give --lerobot-action action to use it as one, or {hint}"
        )
    return key, list(range(6))


def choose_image(path: Path, feats: dict[str, Any], flag: str | None) -> str:
    """The camera feature of the shard's `image`: the flag's, else the only image or video feature, else the
    wrist camera's (`observation.images.wrist`, as demotape exports it)."""
    cameras = sorted(k for k, f in feats.items() if spec.is_visual(f))
    if flag is not None:
        if flag not in cameras:
            raise DatasetError(f"{path}: no image or video feature {flag!r}; cameras: {', '.join(cameras) or 'none'}")
        return flag
    if len(cameras) == 1:
        return cameras[0]
    if spec.IMAGE_KEY in cameras:
        return spec.IMAGE_KEY
    if not cameras:
        raise DatasetError(f"{path}: no image or video feature; features: {', '.join(sorted(feats))}")
    raise DatasetError(f"{path}: several cameras, choose one with --lerobot-image: {', '.join(cameras)}")


def read_episodes(path: Path) -> pa.Table:
    """meta/episodes/ (without its stats columns), sorted by episode index.

    Raises:
        DatasetError: missing, unreadable (truncated) or lacking LeRobot's columns.
    """
    files = sorted((path / spec.EPISODES_DIR).glob("*/*.parquet"))
    if not files:
        raise DatasetError(f"{path}: no {spec.EPISODES_DIR}/chunk-*/file-*.parquet")
    tables = []
    for f in files:
        try:
            names = [n for n in pq.read_schema(f).names if not n.startswith("stats/")]
            tables.append(pq.read_table(f, columns=names))
        except (OSError, pa.ArrowInvalid) as err:
            raise DatasetError(f"cannot read {f}: {err}") from None
    table = pa.concat_tables(tables, promote_options="default")
    missing = [c for c in spec.EPISODE_COLUMNS if c not in table.column_names]
    if missing:
        raise DatasetError(f"{path}: {spec.EPISODES_DIR} lacks {', '.join(missing)}")
    return table.sort_by("episode_index")


def _file_of(info: dict[str, Any], template_key: str, row: dict[str, Any], prefix: str, **extra: str) -> str:
    return str(info[template_key]).format(
        chunk_index=int(row[f"{prefix}/chunk_index"]), file_index=int(row[f"{prefix}/file_index"]), **extra
    )


def read_frames(path: Path, info: dict[str, Any], episodes: pa.Table, columns: list[str]) -> pa.Table:
    """The data files' `columns`, sorted by (episode, frame), checked against the episodes' lengths.

    Raises:
        DatasetError: a data file missing, truncated or without a column; rows that do not match an episode.
    """
    rows = episodes.to_pylist()
    names = sorted({_file_of(info, "data_path", r, "data") for r in rows})
    tables = []
    for name in names:
        try:
            available = pq.read_schema(path / name).names
            absent = [c for c in columns if c not in available]
            if absent:
                raise DatasetError(f"{path / name} has no column {', '.join(absent)}; features: {', '.join(available)}")
            tables.append(pq.read_table(path / name, columns=columns))
        except (OSError, pa.ArrowInvalid) as err:
            raise DatasetError(f"cannot read {path / name}: {err}") from None
    data = pa.concat_tables(tables).sort_by([("episode_index", "ascending"), ("frame_index", "ascending")])
    episode = data.column("episode_index").to_numpy()
    frame = data.column("frame_index").to_numpy()
    stray = sorted(set(np.unique(episode).tolist()) - {int(r["episode_index"]) for r in rows})
    if stray:
        raise DatasetError(f"{path}: the data holds episode {stray[0]}, which {spec.EPISODES_DIR} does not list")
    stamps = data.column("timestamp").to_numpy()
    back = np.flatnonzero((np.diff(stamps) < 0) & (np.diff(episode) == 0))
    if len(back):
        raise DatasetError(
            f"{path}: episode {episode[back[0]]}'s timestamps go backwards at frame {frame[back[0]] + 1}"
        )
    for r in rows:
        mine = frame[episode == r["episode_index"]]
        if len(mine) != r["length"] or not np.array_equal(mine, np.arange(r["length"])):
            raise DatasetError(
                f"{path}: episode {r['episode_index']} has {len(mine)} frames in its data, its length is "
                f"{r['length']}: truncated or tampered?"
            )
    return data


def _jpeg(image: npt.NDArray[np.uint8]) -> bytes | None:
    ok, out = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, RAW_JPEG_QUALITY])
    return out.tobytes() if ok else None


def stored_images(column: pa.ChunkedArray) -> list[bytes | None]:
    """An image column's frames as JPEG: JPEG bytes as stored, others (PNG) decoded and encoded once."""
    out: list[bytes | None] = []
    for value in column.combine_chunks().field("bytes").to_pylist():
        if value is None:
            out.append(None)
        elif value[:2] == b"\xff\xd8" and value.rstrip(b"\x00")[-2:] == b"\xff\xd9":
            out.append(value)
        else:
            image = cv2.imdecode(np.frombuffer(value, np.uint8), cv2.IMREAD_COLOR)
            out.append(None if image is None else _jpeg(np.asarray(image, np.uint8)))
    return out


def video_images(path: Path, info: dict[str, Any], key: str, episodes: pa.Table, data: pa.Table) -> list[bytes | None]:
    """Each frame's video frame (at the episode's from_timestamp + its timestamp) as JPEG, in data order.

    Raises:
        DatasetError: a video file is missing or cannot be decoded, or lacks a frame within LeRobot's tolerance.
    """
    prefix = f"videos/{key}"
    if f"{prefix}/from_timestamp" not in episodes.column_names:
        raise DatasetError(f"{path}: {spec.EPISODES_DIR} has no {prefix}/* columns for video feature {key}")
    start = {int(r["episode_index"]): r for r in episodes.to_pylist()}
    episode = data.column("episode_index").to_numpy()
    stamps = data.column("timestamp").to_numpy().astype(np.float64)
    out: list[bytes | None] = [None] * data.num_rows
    by_file: dict[str, list[int]] = {}
    for i, e in enumerate(episode.tolist()):
        by_file.setdefault(_file_of(info, "video_path", start[e], prefix, video_key=key), []).append(i)
    for name, rows in by_file.items():
        if not (path / name).is_file():
            raise DatasetError(f"{path}: video file {name} is missing")
        want = np.array([start[episode[i]][f"{prefix}/from_timestamp"] + stamps[i] for i in rows])
        order = np.argsort(want, kind="stable")
        for t, bgr in decode(path / name):
            lo, hi = np.searchsorted(want[order], [t - spec.TOLERANCE_S, t + spec.TOLERANCE_S], side="left")
            if hi > lo:
                jpeg = _jpeg(bgr)
                for j in order[lo:hi]:
                    out[rows[j]] = jpeg
        lost = [rows[j] for j in order if out[rows[j]] is None]
        if lost:
            raise DatasetError(
                f"{path / name} has no frame within {spec.TOLERANCE_S:g} s of {want[rows.index(lost[0])]:.4f} s "
                f"({len(lost)} frames missing): truncated?"
            )
    return out


def dataset_sha256(path: Path) -> str:
    """sha256 over every file of the dataset directory (relative names and contents, in name order)."""
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(path)).encode() + b"\0")
        with open(f, "rb") as fh:
            while block := fh.read(1 << 20):
                h.update(block)
    return h.hexdigest()


def describe_lerobot(path: Path) -> dict[str, Any]:
    """What `demotape info DIR` shows of a LeRobot v3.0 dataset: counts, features, files, whether its action
    is a twist `slice` takes as it is, and demotape's export record where there is one.

    Raises:
        DatasetError: not a LeRobot v3.0 dataset, or its episodes metadata cannot be read.
    """
    info = load_info(path)
    feats = info["features"]
    episodes = read_episodes(path)
    lengths = episodes.column("length").to_pylist()
    try:
        choose_action(path, feats, None)
        action = "a twist (vx ... wz): slice takes it as it is"
    except DatasetError as err:
        action = str(err).split(": ", 1)[-1]
    files = sorted(p for p in path.rglob("*") if p.is_file())
    tasks = (
        sorted({t for ts in episodes.column("tasks").to_pylist() for t in ts})
        if "tasks" in episodes.column_names
        else []
    )
    try:
        demotape = json.loads((path / spec.DEMOTAPE).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        demotape = None  # not a demotape export, or its record is unreadable: LeRobot's files are what counts
    return {
        "path": str(path),
        "kind": "lerobot",
        "codebase_version": info["codebase_version"],
        "fps": info["fps"],
        "episodes": len(lengths),
        "frames": int(sum(lengths)),
        "seconds": float(sum(lengths)) / info["fps"],
        "total_frames_in_info": info.get("total_frames"),
        "tasks": tasks,
        "splits": info.get("splits", {}),
        "robot_type": info.get("robot_type"),
        "features": {k: {"dtype": f["dtype"], "shape": f["shape"], "names": _names(f)} for k, f in feats.items()},
        "action": action,
        "files": {
            "data": sum(1 for p in files if p.parts[len(path.parts)] == "data"),
            "videos": sum(1 for p in files if p.suffix == ".mp4"),
            "bytes": sum(p.stat().st_size for p in files),
        },
        "demotape": (
            {k: demotape.get(k) for k in ("shard", "task", "resampling", "demotape_version")}
            if isinstance(demotape, dict)
            else None
        ),
    }
