"""What demotape reads and writes of the LeRobotDataset v3.0 layout: paths, feature keys, the default features.

One place for the names both directions use (`export.py` writes them, `_read.py` reads them),
taken from LeRobot 0.7.1's `lerobot/datasets/utils.py` and checked against datasets its own writer made
(tests/data/lerobot/). See docs/dataset.md, "LeRobot".
"""

from __future__ import annotations

from typing import Any

from demotape.robot import TWIST_AXES

from .._write import POSE_COLUMNS

CODEBASE_VERSION = "v3.0"
INFO = "meta/info.json"
STATS = "meta/stats.json"
TASKS = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
# demotape's own record beside LeRobot's files (LeRobot ignores it): provenance and the resampling report.
DEMOTAPE = "meta/demotape.json"
DEMOTAPE_FORMAT_VERSION = 1
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = EPISODES_DIR + "/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE = 1000  # files per chunk directory
DATA_FILE_MB = 100  # a data file is closed once it holds this much (LeRobot's defaults)
VIDEO_FILE_MB = 200

CAMERA_PREFIX = "observation.images."  # a camera's feature is this and its name
IMAGE_KEY = CAMERA_PREFIX + "wrist"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
INTERVENTION_KEY = "intervention"  # the name LeRobot's DAgger rollouts give the operator-takeover flag
ACTION_NAMES = TWIST_AXES
STATE_NAMES = POSE_COLUMNS
IMAGE_NAMES = ["height", "width", "channels"]

# The columns every LeRobot frame has, in LeRobot's order.
DEFAULT_FEATURES: dict[str, dict[str, Any]] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
STAT_NAMES = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
# LeRobot's timestamp tolerance (LeRobotDataset's tolerance_s default): a video frame answers a query this close.
TOLERANCE_S = 1e-4
EPISODE_COLUMNS = ("episode_index", "length", "dataset_from_index", "dataset_to_index", "data/chunk_index")


def chunk_and_file(n: int) -> dict[str, int]:
    """The chunk and file index of the n-th file of a kind (CHUNKS_SIZE files per chunk)."""
    return {"chunk_index": n // CHUNKS_SIZE, "file_index": n % CHUNKS_SIZE}


def is_visual(feature: dict[str, Any]) -> bool:
    """A camera feature: stored as video files or as images in the Parquet."""
    return feature.get("dtype") in ("video", "image")
