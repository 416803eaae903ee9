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

from .._write import POSE_COLUMNS, TWIST_COLUMNS
from ..errors import DatasetError
from . import _spec as spec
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


def features(
    images: bool, state: bool, intervention: bool, size: tuple[int, int], fps: int, vcodec: str, crf: int
) -> dict[str, dict[str, Any]]:
    """The LeRobot features of an export, in LeRobot's order (camera, state, action, flags, defaults)."""
    height, width = size
    camera: dict[str, Any] = {"dtype": "image" if images else "video", "shape": [height, width, 3]}
    camera["names"] = spec.IMAGE_NAMES
    if not images:
        camera["info"] = {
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
    out: dict[str, dict[str, Any]] = {spec.IMAGE_KEY: camera}
    if state:
        out[spec.STATE_KEY] = {"dtype": "float32", "shape": [7], "names": list(spec.STATE_NAMES)}
        out[spec.STATE_KEY]["frame"] = "base: the flange (tool0) pose, position [m], quaternion x, y, z, w"
    out[spec.ACTION_KEY] = {"dtype": "float32", "shape": [6], "names": list(spec.ACTION_NAMES)}
    out[spec.ACTION_KEY]["frame"] = "tool0 (end-effector): the teacher twist [m/s, rad/s]"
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


def frame_table(
    shard: pa.Table, rows: npt.NDArray[np.int64], episode: int, start: int, feats: dict[str, Any], fps: int
) -> pa.Table:
    """One episode's rows of the data file: shard rows `rows`, as frames 0... of `episode` from index `start`."""
    taken = shard.take(pa.array(rows))
    n = len(rows)
    k = np.arange(n, dtype=np.int64)
    columns: dict[str, Any] = {}
    if feats[spec.IMAGE_KEY]["dtype"] == "image":
        names = [f"frame-{i:06d}.jpg" for i in range(n)]
        columns[spec.IMAGE_KEY] = pa.StructArray.from_arrays(
            [taken.column("image").combine_chunks(), pa.array(names, pa.string())], fields=list(IMAGE_TYPE)
        )
    if spec.STATE_KEY in feats:
        pose = np.stack([taken.column(f"pose_{c}").to_numpy() for c in POSE_COLUMNS], axis=1)
        columns[spec.STATE_KEY] = _fixed(pose.astype(np.float32))
    twist = np.stack([taken.column(c).to_numpy() for c in TWIST_COLUMNS], axis=1)
    columns[spec.ACTION_KEY] = _fixed(twist.astype(np.float32))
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


class EpisodeFiles:
    """The data and video files episodes are appended to; a new file starts after an episode that fills one.

    Args:
        root: the dataset directory being written.
        feats: the export's features.
        fps: frame rate [Hz].
        vcodec, crf: the video encoder and its quality.
    """

    def __init__(self, root: Path, feats: dict[str, Any], fps: int, vcodec: str, crf: int) -> None:
        self.root, self.fps, self.vcodec, self.crf = root, fps, vcodec, crf
        self.schema = data_schema(feats)
        self.video = feats[spec.IMAGE_KEY]["dtype"] == "video"
        self.height, self.width = feats[spec.IMAGE_KEY]["shape"][:2]
        if self.video and (self.height % 2 or self.width % 2):
            size = f"{self.width}x{self.height}"
            raise DatasetError(f"a {size} camera cannot be a yuv420p video (odd size); use --images")
        self._data_n = self._video_n = 0
        self._data: pq.ParquetWriter | None = None
        self._data_bytes = 0
        self._writer: VideoWriter | None = None
        self._video_start = 0

    def add_video_frame(self, bgr: npt.NDArray[np.uint8]) -> None:
        """Encodes the next frame of the episode being written."""
        if bgr.shape[:2] != (self.height, self.width):
            raise DatasetError(f"a shard image is {bgr.shape[1]}x{bgr.shape[0]}, not {self.width}x{self.height}")
        if self._writer is None:
            path = self.root / spec.VIDEO_PATH.format(video_key=spec.IMAGE_KEY, **spec.chunk_and_file(self._video_n))
            self._writer = VideoWriter(path, self.fps, self.width, self.height, self.vcodec, self.crf)
        self._writer.add(bgr, keyframe=self._writer.frames == self._video_start)  # an episode starts here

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
        if self.video:
            where.update(self._close_video_episode(frames.num_rows))
        return where

    def _close_video_episode(self, n: int) -> dict[str, Any]:
        assert self._writer is not None and self._writer.frames == self._video_start + n
        key = f"videos/{spec.IMAGE_KEY}"
        where: dict[str, Any] = {f"{key}/{k}": v for k, v in spec.chunk_and_file(self._video_n).items()}
        where[f"{key}/from_timestamp"] = self._video_start / self.fps
        where[f"{key}/to_timestamp"] = (self._video_start + n) / self.fps
        self._video_start += n
        if self._writer.bytes_written() >= spec.VIDEO_FILE_MB << 20:
            self._close_video()
        return where

    def _close_data(self) -> None:
        if self._data is not None:
            self._data.close()
            self._data, self._data_bytes, self._data_n = None, 0, self._data_n + 1

    def _close_video(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer, self._video_start, self._video_n = None, 0, self._video_n + 1

    def close(self) -> None:
        """Finishes the open files."""
        self._close_data()
        self._close_video()


def _compression(schema: pa.Schema) -> dict[str, str]:
    """JPEG does not compress further; the rest is small (snappy, LeRobot's choice)."""
    return {name: ("NONE" if name == spec.IMAGE_KEY else "SNAPPY") for name in schema.names}
