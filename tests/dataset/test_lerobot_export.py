"""`dataset export --to lerobot`: the LeRobotDataset v3.0 layout, read back with pyarrow and PyAV alone and held
against a dataset LeRobot 0.7.1 wrote itself (tests/data/lerobot/video), and opened by Rerun."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

from demotape.dataset import DatasetError, ExportConfig, Shard, SliceConfig, export_lerobot, slice_sessions
from demotape.recorder import RecordResult
from tests._lerobot import VIDEO
from tests._rrd import RERUN

KEY = "observation.images.wrist"
# How this process was scheduled when the tests were collected, before any export ran.
START = (os.sched_getscheduler(0), os.sched_getparam(0)) if hasattr(os, "sched_getscheduler") else None


@pytest.fixture(scope="module")
def thinned(session: RecordResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The session sliced as the fast study slices (`--fps 15.5`): frames 1 or 2 camera ticks apart."""
    out = tmp_path_factory.mktemp("thinned")
    (summary,) = slice_sessions(SliceConfig((session.path,), out, (1.0,), fps=15.5, val_fraction=0.5))
    return summary.path


@pytest.fixture(scope="module")
def exported(shard: Path, thinned: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path]]:
    """name -> (shard, its export): the 30 Hz shard as video and as images, the thinned one as video."""
    out = tmp_path_factory.mktemp("exports")
    made = {}
    for name, source, images in (("video", shard, False), ("images", shard, True), ("thinned", thinned, False)):
        export_lerobot(ExportConfig(source, out / name, "lerobot", images=images))
        made[name] = (source, out / name)
    return made


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


def _frames(root: Path) -> dict[str, np.ndarray]:
    table = pq.read_table(root / "data/chunk-000/file-000.parquet")
    return {c: np.asarray(table.column(c).to_pylist()) for c in table.column_names if c != KEY}


@pytest.mark.parametrize("name", ["video", "images"])
def test_the_layout_is_the_one_lerobot_writes(exported: dict[str, tuple[Path, Path]], name: str) -> None:
    _, root = exported[name]
    ours, theirs = _json(root / "meta/info.json"), _json(VIDEO / "meta/info.json")
    assert list(ours) == list(theirs)  # the same keys in LeRobot's order
    assert ours["codebase_version"] == "v3.0" and isinstance(ours["fps"], int)
    assert ours["video_path"] == (theirs["video_path"] if name == "video" else None)
    assert ours["features"][KEY]["dtype"] == ("video" if name == "video" else "image")
    if name == "video":
        assert set(ours["features"][KEY]["info"]) == set(theirs["features"][KEY]["info"])
    assert ours["features"]["action"]["names"] == ["vx", "vy", "vz", "wx", "wy", "wz"]
    assert ours["features"]["observation.state"]["names"] == ["x", "y", "z", "qx", "qy", "qz", "qw"]
    for key in ("action", "observation.state", "intervention", "timestamp", "frame_index", "index", "task_index"):
        assert {k: ours["features"][key][k] for k in ("dtype", "shape")} == {
            k: theirs["features"][key][k] for k in ("dtype", "shape")
        }
    ep = "meta/episodes/chunk-000/file-000.parquet"
    mine, lerobot = pq.read_schema(root / ep), pq.read_schema(VIDEO / ep)
    wanted = set(lerobot.names) if name == "video" else {n for n in lerobot.names if not n.startswith("videos/")}
    assert set(mine.names) == wanted
    assert all(mine.field(n).type == lerobot.field(n).type for n in mine.names if "/" + KEY not in n)
    data, ref = (
        pq.read_schema(root / "data/chunk-000/file-000.parquet"),
        pq.read_schema(VIDEO / "data/chunk-000/file-000.parquet"),
    )
    assert all(data.field(n).type == ref.field(n).type for n in ref.names)
    assert b"huggingface" in data.metadata
    tasks = pq.read_table(root / "meta/tasks.parquet")
    assert tasks.schema.remove_metadata() == pq.read_schema(VIDEO / "meta/tasks.parquet").remove_metadata()
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    stats, ref_stats = _json(root / "meta/stats.json"), _json(VIDEO / "meta/stats.json")
    assert set(stats) == set(ours["features"]) and all(set(stats[k]) == set(ref_stats[k]) for k in ref_stats)
    assert np.asarray(stats[KEY]["mean"]).shape == (3, 1, 1)


def test_episodes_are_the_demos_train_first_and_the_splits_say_which(
    exported: dict[str, tuple[Path, Path]],
) -> None:
    shard_path, root = exported["video"]
    shard = Shard(shard_path)
    info, record = _json(root / "meta/info.json"), _json(root / "meta/demotape.json")
    demos = shard.manifest["split"]["train_demos"] + shard.manifest["split"]["val_demos"]
    assert info["total_episodes"] == len(demos) == 2
    assert [[e["session_id"], e["demo_index"]] for e in record["episodes"]] == demos
    assert info["splits"] == {"train": "0:1", "val": "1:2"}
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["length"] for e in episodes] == [e["frames"] for e in record["episodes"]]
    assert episodes[0]["dataset_from_index"] == 0 and episodes[-1]["dataset_to_index"] == info["total_frames"]
    assert all(a["dataset_to_index"] == b["dataset_from_index"] for a, b in itertools.pairwise(episodes))
    assert info["total_frames"] == shard.manifest["frames"]  # 30 Hz frames are on the grid: none left out
    assert record["resampling"]["left_out"] == 0 and record["resampling"]["fps"] == info["fps"] == 30
    assert record["shard"]["manifest_sha256"] == shard.manifest_sha256
    assert record["shard"]["content_sha256"] == shard.content_sha256  # the rows', whatever provenance says


@pytest.mark.parametrize("name", ["video", "images", "thinned"])
def test_timestamps_are_frame_index_over_fps_and_actions_are_the_shards_twists(
    exported: dict[str, tuple[Path, Path]], name: str
) -> None:
    shard_path, root = exported[name]
    fps = _json(root / "meta/info.json")["fps"]
    frames = _frames(root)
    assert np.array_equal(frames["timestamp"], (frames["frame_index"] / fps).astype(np.float32))
    assert np.array_equal(frames["index"], np.arange(len(frames["index"])))
    table = Shard(shard_path).table()
    row = {s: i for i, s in enumerate(table.column("stamp_ns").to_pylist())}
    stamps = [s for e in _json(root / "meta/demotape.json")["episodes"] for s in e["stamp_ns"]]
    rows = np.array([row[s] for s in stamps])  # every exported frame is a recorded frame, none twice
    assert len(set(rows.tolist())) == len(rows)
    twists = np.stack([table.column(c).to_numpy() for c in ("vx", "vy", "vz", "wx", "wy", "wz")], axis=1)[rows]
    assert np.abs(np.stack(frames["action"]) - twists).max() == 0.0
    poses = np.stack([table.column(f"pose_{c}").to_numpy() for c in ("x", "y", "z", "qx", "qy", "qz", "qw")], 1)
    assert np.abs(np.stack(frames["observation.state"]) - poses[rows]).max() == 0.0
    assert not frames["intervention"].any()  # a teleop session: no corrections


def test_the_thinned_shard_goes_on_a_15_hz_grid_and_says_what_it_left_out(
    exported: dict[str, tuple[Path, Path]],
) -> None:
    shard_path, root = exported["thinned"]
    record = _json(root / "meta/demotape.json")["resampling"]
    shard_frames = Shard(shard_path).manifest["frames"]
    assert record["fps"] == 15 and record["shard_frames"] == shard_frames
    assert 0 < record["left_out"] < 0.05 * shard_frames and record["frames"] == shard_frames - record["left_out"]
    assert 30 < record["max_offset_ms"] <= 1000 / 30 + 1e-5  # a camera tick at most: half a 15 Hz period
    for episode in _json(root / "meta/demotape.json")["episodes"]:
        stamps = np.array(episode["stamp_ns"])
        grid = np.arange(len(stamps)) * 1_000_000_000 // 15
        assert np.abs((stamps - stamps[0]) - grid).max() <= 1e9 / 30 + 1


def test_the_video_holds_every_frame_at_its_time_with_a_keyframe_at_each_episode(
    exported: dict[str, tuple[Path, Path]],
) -> None:
    _, root = exported["thinned"]
    fps = _json(root / "meta/info.json")["fps"]
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    with av.open(str(root / f"videos/{KEY}/chunk-000/file-000.mp4")) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name in ("libdav1d", "av1") and stream.average_rate == fps
        keys = {float(p.pts * stream.time_base) for p in container.demux(stream) if p.is_keyframe and p.pts is not None}
    with av.open(str(root / f"videos/{KEY}/chunk-000/file-000.mp4")) as container:
        times = [float(f.pts * f.time_base) for f in container.decode(video=0)]
    assert np.allclose(times, np.arange(sum(e["length"] for e in episodes)) / fps, atol=1e-6)
    for e in episodes:
        assert e[f"videos/{KEY}/from_timestamp"] in keys  # an episode can be cut out at its start
        assert e[f"videos/{KEY}/to_timestamp"] == pytest.approx(e[f"videos/{KEY}/from_timestamp"] + e["length"] / fps)


def test_images_mode_stores_the_recorded_jpeg_bytes_unchanged(exported: dict[str, tuple[Path, Path]]) -> None:
    shard_path, root = exported["images"]
    stored = pq.read_table(root / "data/chunk-000/file-000.parquet").column(KEY).combine_chunks()
    ours = stored.field("bytes").to_pylist()
    table = Shard(shard_path).table(["stamp_ns", "image"])
    by_stamp = dict(zip(table.column("stamp_ns").to_pylist(), table.column("image").to_pylist(), strict=True))
    stamps = [s for e in _json(root / "meta/demotape.json")["episodes"] for s in e["stamp_ns"]]
    assert ours == [by_stamp[s] for s in stamps]
    assert not (root / "videos").exists()


def test_an_existing_output_is_kept_without_force_and_a_failed_export_leaves_nothing(
    shard: Path, tmp_path: Path
) -> None:
    out = tmp_path / "lerobot"
    out.mkdir()
    (out / "keep").write_text("mine")
    with pytest.raises(DatasetError, match="exists; pass --force"):
        export_lerobot(ExportConfig(shard, out, "lerobot"))
    with pytest.raises(DatasetError, match="grid slots without a recorded frame"):
        export_lerobot(ExportConfig(shard, out, "lerobot", fps=60, force=True))  # 30 Hz frames cannot fill 60 Hz
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lerobot"] and (out / "keep").read_text() == "mine"
    export_lerobot(ExportConfig(shard, out, "lerobot", images=True, force=True))
    assert not (out / "keep").exists() and (out / "meta/info.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lerobot"]


def test_rerun_opens_the_export_one_recording_per_episode(
    exported: dict[str, tuple[Path, Path]], tmp_path: Path
) -> None:
    from rerun.chunk import RrdReader

    _, root = exported["thinned"]
    rrd = tmp_path / "export.rrd"
    done = subprocess.run(
        [RERUN, str(root), "--port", "auto", "--save", str(rrd)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and rrd.is_file(), done.stderr
    assert "Failed to load" not in done.stderr, done.stderr
    lengths = [e["length"] for e in pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()]
    reader = RrdReader(rrd)
    stores = reader.recordings()
    assert len(stores) == len(lengths)
    for store in stores:
        entities = {c.entity_path for c in reader.store(store=store).stream().to_chunks()}
        assert {"/action", "/observation.state", f"/{KEY}"} <= entities


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="no POSIX scheduling calls here")
def test_a_video_export_leaves_this_process_s_scheduling_as_it_was(shard: Path, tmp_path: Path) -> None:
    """SVT-AV1 run as root puts the thread that opens it on SCHED_FIFO 99; every process started after (Ray
    workers, subprocesses) inherited it and busy ones starved the machine. The export puts it back."""
    export_lerobot(ExportConfig(shard, tmp_path / "out", "lerobot"))
    assert (os.sched_getscheduler(0), os.sched_getparam(0)) == START  # also after the module's other exports
