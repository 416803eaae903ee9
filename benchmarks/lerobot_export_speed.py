"""Benchmark: `dataset export --to lerobot` of the cup-20 shard vs a bare pyarrow + PyAV write of the same frames.

The cup-20 shard is what the fast study trains on: a 20-minute recording sliced at `--minutes 20 --fps 15.5`.
The baseline writes exactly the frames the export writes (the same rows, the same codec and settings): each
JPEG decoded with OpenCV and encoded into one mp4 with PyAV, the action, state, timestamp and index columns
in one Parquet file with pyarrow; no grid, stats, metadata, fsync or rename. Target (issue #23): export
throughput >= 0.7x the baseline's, measured in the same run; the ratio is bare time / export time (medians).

    python benchmarks/lerobot_export_speed.py [--inputs SESSION.mcap ... | --shard DIR] [--repeats 3] [--images]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
from pathlib import Path

os.environ.setdefault("SVT_LOG", "1")  # before PyAV loads SVT-AV1, which prints its configuration otherwise
import av
import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from _common import median_seconds, sessions

from demotape.dataset import ExportConfig, Shard, SliceConfig, export_lerobot, slice_sessions
from demotape.dataset.lerobot._video import codec_options
from demotape.dataset.lerobot.export import _plan

TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")
POSE = tuple(f"pose_{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw"))


def bare_write(table: pa.Table, rows: np.ndarray, fps: int, out: Path, images: bool) -> None:
    """The same frames written with pyarrow and PyAV directly, nothing else."""
    out.mkdir(parents=True, exist_ok=True)
    taken = table.take(pa.array(rows))
    columns = {
        "action": pa.FixedSizeListArray.from_arrays(
            pa.array(np.stack([taken.column(c).to_numpy() for c in TWIST], 1).reshape(-1)), 6
        ),
        "observation.state": pa.FixedSizeListArray.from_arrays(
            pa.array(np.stack([taken.column(c).to_numpy() for c in POSE], 1).reshape(-1)), 7
        ),
        "timestamp": pa.array((np.arange(len(rows)) / fps).astype(np.float32)),
        "index": pa.array(np.arange(len(rows), dtype=np.int64)),
    }
    if images:
        columns["image"] = taken.column("image")
    pq.write_table(pa.table(columns), out / "data.parquet")
    if images:
        return
    jpegs = taken.column("image").to_pylist()
    first = cv2.imdecode(np.frombuffer(jpegs[0], np.uint8), cv2.IMREAD_COLOR)
    with av.open(str(out / "video.mp4"), "w", options={"movflags": "faststart"}) as container:
        stream = container.add_stream("libsvtav1", rate=fps, options=codec_options("libsvtav1", 30))
        stream.pix_fmt, stream.width, stream.height = "yuv420p", first.shape[1], first.shape[0]
        for k, jpeg in enumerate(jpegs):
            frame = av.VideoFrame.from_ndarray(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), "bgr24")
            frame.pts = k
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", nargs="*", type=Path)
    parser.add_argument("--shard", type=Path, help="an existing shard (default: slice the inputs as cup-20)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--images", action="store_true", help="export the JPEG bytes instead of a video")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        shard_path = args.shard
        if shard_path is None:
            paths = sessions(args.inputs, Path(tmp) / "rec")
            config = SliceConfig(tuple(paths), Path(tmp) / "shards", (20.0,), fps=15.5)
            (summary,) = slice_sessions(config, warn=lambda line: None)
            shard_path = summary.path
        table = Shard(shard_path).table()
        plan = _plan(table, None)
        rows = np.concatenate(plan.rows)
        bare_out, export_out = Path(tmp) / "bare", Path(tmp) / "lerobot"

        def run_bare() -> None:
            shutil.rmtree(bare_out, ignore_errors=True)
            bare_write(table, rows, plan.fps, bare_out, args.images)

        def run_export() -> None:
            export_lerobot(ExportConfig(shard_path, export_out, "lerobot", images=args.images, force=True))

        run_bare()  # warms the page cache and the codec for both
        bare = median_seconds(run_bare, args.repeats)
        exported = median_seconds(run_export, args.repeats)
        report = export_lerobot(ExportConfig(shard_path, export_out, "lerobot", images=args.images, force=True))
    print(
        f"shard {shard_path.name}: {table.num_rows} frames; export: {report.episodes} episodes, {report.frames} "
        f"frames at {report.fps} fps ({report.left_out} left out by the grid), camera {report.camera}"
    )
    print(f"bare pyarrow + av write: {bare:.2f} s ({len(rows) / bare:.0f} frames/s); export: {exported:.2f} s")
    print(f"throughput ratio export / bare: {bare / exported:.2f} (target >= 0.7)")


if __name__ == "__main__":
    main()
