"""The files of a LeRobot export: the features dict, info.json, the frame tables, tasks.parquet, and the data
and video files the episodes go into (a new file once one holds LeRobot's 100 MB / 200 MB)."""

from __future__ import annotations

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
from ._sensors import GRIPPER_NAME, OPENING_NAME, Component, ExportLayout
from ._video import GOP, PIX_FMT, SVTAV1_PRESET, VideoWriter

_ARROW = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}
_CANONICAL = {"libsvtav1": "av1", "h264": "h264"}  # what FFmpeg (and LeRobot's info) calls each codec
IMAGE_TYPE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])  # Hugging Face datasets' Image


def decode_jpeg(jpeg: bytes) -> npt.NDArray[np.uint8]:
    """A shard's JPEG as BGR pixels.

    Raises:
        DatasetError: the bytes do not decode.
    """
    bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError("a shard image does not decode as JPEG: tampered shard?")
    return np.asarray(bgr, np.uint8)


_POSE_TEXT = "base: the flange (tool0) pose, position [m], quaternion x, y, z, w"
_WRENCH_TEXT = "fx ... tz: the wrist wrench in tool0, tool weight compensated [N, N m]"
_OPENING_TEXT = "gripper_opening: the measured opening between the fingers [m]"
_TWIST_TEXT = "tool0 (end-effector): the teacher twist [m/s, rad/s]"
_GRIPPER_TEXT = "gripper: the gripper command, 0 open to 1 closed"


def _video_info(height: int, width: int, fps: int, vcodec: str, crf: int) -> dict[str, Any]:
    """A video feature's `info`, with LeRobot 0.7's keys in its order."""
    return {
        "video.height": height,
        "video.width": width,
        "video.codec": _CANONICAL[vcodec],
        "video.pix_fmt": PIX_FMT,
        "video.fps": fps,
        "video.channels": 3,
        "has_audio": False,
        "video.g": GOP,
        "video.crf": crf,
        "video.preset": SVTAV1_PRESET if vcodec == "libsvtav1" else None,
        "video.fast_decode": 0,
        "video.video_backend": "pyav",
        "video.extra_options": {},
        "is_depth_map": False,
    }


def _state_text(names: list[str]) -> str:
    """The state feature's `frame`: what each part is, in what frame and unit."""
    parts = [_POSE_TEXT] * ("x" in names) + [_WRENCH_TEXT] * ("fx" in names) + [_OPENING_TEXT] * (OPENING_NAME in names)
    return "; ".join(parts)


def features(
    images: bool,
    layout: ExportLayout,
    sizes: dict[str, tuple[int, int]],
    intervention: bool,
    fps: int,
    vcodec: str,
    crf: int,
) -> dict[str, dict[str, Any]]:
    """The LeRobot features of an export, in LeRobot's order (cameras, state, action, flags, defaults).

    Args:
        images: the cameras as images in the Parquet (else as video).
        layout: the cameras, state and action components (`_sensors.export_layout`).
        sizes: each camera's (height, width) [px], by feature key.
        intervention: whether to write the `intervention` flag.
        fps, vcodec, crf: the frame rate [Hz] and the video encoder and quality.
    """
    out: dict[str, dict[str, Any]] = {}
    for camera in layout.cameras:
        height, width = sizes[camera.key]
        feature: dict[str, Any] = {"dtype": "image" if images else "video", "shape": [height, width, 3]}
        feature["names"] = spec.IMAGE_NAMES
        if not images:
            feature["info"] = _video_info(height, width, fps, vcodec, crf)
        out[camera.key] = feature
    if layout.state:
        names = [p.name for p in layout.state]
        out[spec.STATE_KEY] = {"dtype": "float32", "shape": [len(names)], "names": names}
        out[spec.STATE_KEY]["frame"] = _state_text(names)
    names = [p.name for p in layout.action]
    out[spec.ACTION_KEY] = {"dtype": "float32", "shape": [len(names)], "names": names}
    out[spec.ACTION_KEY]["frame"] = "; ".join([_TWIST_TEXT] + [_GRIPPER_TEXT] * (GRIPPER_NAME in names))
    if intervention:
        out[spec.INTERVENTION_KEY] = {"dtype": "bool", "shape": [1], "names": None}
    return {**out, **{k: dict(v) for k, v in spec.DEFAULT_FEATURES.items()}}


def _arrow_type(feature: dict[str, Any]) -> pa.DataType:
    if feature["dtype"] == "image":
        return IMAGE_TYPE
    value = _ARROW[feature["dtype"]]
    return value if list(feature["shape"]) == [1] else pa.list_(value, int(feature["shape"][0]))


def _hf_feature(feature: dict[str, Any]) -> dict[str, Any]:
    """The feature as Hugging Face datasets records it in the Parquet's `huggingface` metadata."""
    if feature["dtype"] == "image":
        return {"_type": "Image"}
    value = {"dtype": feature["dtype"], "_type": "Value"}
    if list(feature["shape"]) == [1]:
        return value
    return {"feature": value, "length": feature["shape"][0], "_type": "List"}


def data_schema(feats: dict[str, dict[str, Any]]) -> pa.Schema:
    """The data files' schema (video features live in the mp4s), with datasets' feature metadata."""
    stored = {k: f for k, f in feats.items() if f["dtype"] != "video"}
    hf = {"info": {"features": {k: _hf_feature(f) for k, f in stored.items()}}}
    return pa.schema([pa.field(k, _arrow_type(f)) for k, f in stored.items()], metadata={"huggingface": json.dumps(hf)})


def _fixed(values: npt.NDArray[np.float32]) -> pa.FixedSizeListArray:
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), pa.float32()), values.shape[1])


def _vector(taken: pa.Table, parts: tuple[Component, ...]) -> pa.FixedSizeListArray:
    """A float32 vector feature from its shard columns."""
    return _fixed(np.stack([taken.column(p.column).to_numpy() for p in parts], axis=1).astype(np.float32))


def frame_table(
    shard: pa.Table,
    rows: npt.NDArray[np.int64],
    episode: int,
    start: int,
    feats: dict[str, Any],
    fps: int,
    layout: ExportLayout,
) -> pa.Table:
    """One episode's rows of the data file: shard rows `rows`, as frames 0... of `episode` from index `start`."""
    taken = shard.take(pa.array(rows))
    n = len(rows)
    k = np.arange(n, dtype=np.int64)
    columns: dict[str, Any] = {}
    for camera in layout.cameras:
        if feats[camera.key]["dtype"] == "image":
            names = [f"frame-{i:06d}.jpg" for i in range(n)]
            columns[camera.key] = pa.StructArray.from_arrays(
                [taken.column(camera.column).combine_chunks(), pa.array(names, pa.string())], fields=list(IMAGE_TYPE)
            )
    if spec.STATE_KEY in feats:
        columns[spec.STATE_KEY] = _vector(taken, layout.state)
    columns[spec.ACTION_KEY] = _vector(taken, layout.action)
    if spec.INTERVENTION_KEY in feats:
        columns[spec.INTERVENTION_KEY] = pa.array([o == "correction" for o in taken.column("origin").to_pylist()])
    columns["timestamp"] = pa.array((k / fps).astype(np.float32))
    columns["frame_index"] = pa.array(k)
    columns["episode_index"] = pa.array(np.full(n, episode, np.int64))
    columns["index"] = pa.array(start + k)
    columns["task_index"] = pa.array(np.zeros(n, np.int64))
    return pa.table(columns, schema=data_schema(feats))


def info_json(
    fps: int, feats: dict[str, Any], episodes: int, frames: int, splits: dict[str, str], tasks: int
) -> dict[str, Any]:
    """meta/info.json, with LeRobot 0.7's keys in its order."""
    videos = any(f["dtype"] == "video" for f in feats.values())
    return {
        "codebase_version": spec.CODEBASE_VERSION,
        "fps": fps,
        "features": feats,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": spec.CHUNKS_SIZE,
        "data_files_size_in_mb": spec.DATA_FILE_MB,
        "video_files_size_in_mb": spec.VIDEO_FILE_MB,
        "data_path": spec.DATA_PATH,
        "video_path": spec.VIDEO_PATH if videos else None,
        "robot_type": None,
        "splits": splits,
    }


def tasks_table(tasks: list[str]) -> pa.Table:
    """meta/tasks.parquet: task_index per task, the task string as the pandas index (as LeRobot reads it)."""
    pandas = {
        "index_columns": ["task"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object", "metadata": None}
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    fields = [("task_index", pa.int64()), ("task", pa.large_string())]
    schema = pa.schema(fields, metadata={"pandas": json.dumps(pandas)})
    return pa.table({"task_index": list(range(len(tasks))), "task": tasks}, schema=schema)


class _Track:
    """One camera's video files: the open writer, its file number and where the episode being written starts."""

    def __init__(self, key: str, height: int, width: int) -> None:
        if height % 2 or width % 2:
            raise DatasetError(f"{key}: a {width}x{height} camera cannot be a yuv420p video (odd size); use --images")
        self.key, self.height, self.width = key, height, width
        self.writer: VideoWriter | None = None
        self.n = 0  # the file being written
        self.start = 0  # the frame the episode being written starts at


class EpisodeFiles:
    """The data and video files episodes are appended to; a new file starts after an episode that fills one
    (each camera's video files apart, as LeRobot writes them).

    Args:
        root: the dataset directory being written.
        feats: the export's features.
        fps: frame rate [Hz].
        vcodec, crf: the video encoder and its quality.
    """

    def __init__(self, root: Path, feats: dict[str, Any], fps: int, vcodec: str, crf: int) -> None:
        self.root, self.fps, self.vcodec, self.crf = root, fps, vcodec, crf
        self.schema = data_schema(feats)
        self.tracks = {
            k: _Track(k, *f["shape"][:2]) for k, f in feats.items() if spec.is_visual(f) and f["dtype"] == "video"
        }
        self._data_n = 0
        self._data: pq.ParquetWriter | None = None
        self._data_bytes = 0

    def add_video_frame(self, key: str, bgr: npt.NDArray[np.uint8]) -> None:
        """Encodes the next frame of camera `key` in the episode being written."""
        track = self.tracks[key]
        if bgr.shape[:2] != (track.height, track.width):
            size = f"{track.width}x{track.height}"
            raise DatasetError(f"a shard image of {key} is {bgr.shape[1]}x{bgr.shape[0]}, not {size}")
        if track.writer is None:
            path = self.root / spec.VIDEO_PATH.format(video_key=key, **spec.chunk_and_file(track.n))
            track.writer = VideoWriter(path, self.fps, track.width, track.height, self.vcodec, self.crf)
        track.writer.add(bgr, keyframe=track.writer.frames == track.start)  # an episode starts here

    def add_episode(self, frames: pa.Table) -> dict[str, Any]:
        """Appends an episode's rows (its video frames added before); returns where it went, as meta/episodes
        records it."""
        if self._data is None:
            path = self.root / spec.DATA_PATH.format(**spec.chunk_and_file(self._data_n))
            path.parent.mkdir(parents=True, exist_ok=True)
            self._data = pq.ParquetWriter(path, self.schema, compression=_compression(self.schema))
        self._data.write_table(frames, row_group_size=max(1, frames.num_rows))
        where: dict[str, Any] = {f"data/{k}": v for k, v in spec.chunk_and_file(self._data_n).items()}
        self._data_bytes += frames.nbytes
        if self._data_bytes >= spec.DATA_FILE_MB << 20:
            self._close_data()
        for track in self.tracks.values():
            where.update(self._close_video_episode(track, frames.num_rows))
        return where

    def _close_video_episode(self, track: _Track, n: int) -> dict[str, Any]:
        assert track.writer is not None and track.writer.frames == track.start + n
        key = f"videos/{track.key}"
        where: dict[str, Any] = {f"{key}/{k}": v for k, v in spec.chunk_and_file(track.n).items()}
        where[f"{key}/from_timestamp"] = track.start / self.fps
        where[f"{key}/to_timestamp"] = (track.start + n) / self.fps
        track.start += n
        if track.writer.bytes_written() >= spec.VIDEO_FILE_MB << 20:
            self._close_video(track)
        return where

    def _close_data(self) -> None:
        if self._data is not None:
            self._data.close()
            self._data, self._data_bytes, self._data_n = None, 0, self._data_n + 1

    @staticmethod
    def _close_video(track: _Track) -> None:
        if track.writer is not None:
            track.writer.close()
            track.writer, track.start, track.n = None, 0, track.n + 1

    def close(self) -> None:
        """Finishes the open files."""
        self._close_data()
        for track in self.tracks.values():
            self._close_video(track)


def _compression(schema: pa.Schema) -> dict[str, str]:
    """JPEG does not compress further; the rest is small (snappy, LeRobot's choice)."""
    return {name: ("NONE" if name.startswith(spec.CAMERA_PREFIX) else "SNAPPY") for name in schema.names}
