"""`slice`: nested demo-minute shards whose counts an independent reading of the MCAP confirms."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from demotape.dataset import DatasetError, Shard, SliceConfig, slice_sessions
from demotape.recorder import RecordResult

S = 1_000_000_000


def _independent_count(path: Path, minutes: float) -> int:
    """Demo frames under `minutes` of demo clock, counted with the mcap library alone."""
    images, button = [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(
            topics=["/camera/image/compressed", "/teleop/recording"]
        ):
            (images if channel.topic.startswith("/camera") else button).append((message.log_time, msg))
    t0 = images[0][0]
    n = 0
    for t, _ in images:
        state = [m.data for tb, m in button if tb <= t]
        if state and state[-1] and t - t0 < minutes * 60 * S:
            n += 1
    return n


def _slice(inputs: list[Path], out: Path, minutes: tuple[float, ...], **kwargs: object) -> list:
    warnings: list[str] = []
    shards = slice_sessions(SliceConfig(tuple(inputs), out, minutes, **kwargs), warn=warnings.append)  # type: ignore[arg-type]
    return [shards, warnings]


def test_shards_nest_and_match_an_independent_count(session: RecordResult, tmp_path: Path) -> None:
    minutes = (0.25, 0.45, 0.6)  # demos of this session run 12.7-18.0 s and 24.8-30.5 s
    shards, _ = _slice([session.path], tmp_path, minutes)
    counts = [s.images for s in shards]
    assert counts == [_independent_count(session.path, m) for m in minutes]
    assert 0 < counts[0] < counts[1] < counts[2]
    stamps = [set(Shard(s.path).table(["stamp_ns"]).column("stamp_ns").to_pylist()) for s in shards]
    assert stamps[0] < stamps[1] < stamps[2]  # nested prefixes
    assert [s.name for s in shards] == ["cup-0.25", "cup-0.45", "cup-0.6"]


def test_jpeg_bytes_are_copied_untouched(session: RecordResult, tmp_path: Path) -> None:
    (shard,), _ = _slice([session.path], tmp_path, (0.5,))
    table = Shard(shard.path).table(["stamp_ns", "image"])
    stored = dict(zip(table.column("stamp_ns").to_pylist(), table.column("image").to_pylist(), strict=True))
    with open(session.path, "rb") as f:
        for _, _, message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/camera/image/compressed"]
        ):
            if message.log_time in stored:
                assert stored.pop(message.log_time) == bytes(msg.data)
    assert not stored


def test_manifest_records_provenance_stats_and_a_whole_demo_split(session: RecordResult, tmp_path: Path) -> None:
    (summary,), _ = _slice([session.path], tmp_path, (0.6,), val_fraction=0.3, seed=4)
    shard = Shard(summary.path, verify=True)
    m = shard.manifest
    assert m["format_version"] == 1 and m["demo_minutes"] == 0.6
    assert m["frames"] == m["frames_train"] + m["frames_val"] == summary.images
    (source,) = m["sources"]
    assert source["sha256"] == hashlib.sha256(session.path.read_bytes()).hexdigest()
    assert source["kind"] == "demotape" and source["session_id"][:8] in session.path.name
    assert source["topics"] == {
        "image": "/camera/image/compressed",
        "twist": "/teleop/twist",
        "pose": "/robot/ee_pose",
        "button": "/teleop/recording",
    }
    assert m["config"]["val_fraction"] == 0.3 and m["config"]["seed"] == 4
    table = shard.table()
    split = np.array(table.column("split").to_pylist())
    demos = np.array(table.column("demo_index").to_pylist())
    assert not set(demos[split == "val"]) & set(demos[split == "train"])  # never split inside a demo
    assert [d for _, d in m["split"]["val_demos"]] == sorted(set(demos[split == "val"].tolist()))
    twists = np.stack([table.column(c).to_numpy() for c in ("vx", "vy", "vz", "wx", "wy", "wz")], axis=1)
    np.testing.assert_allclose(m["twist"]["mean"], twists[split == "train"].mean(axis=0), atol=1e-6)
    np.testing.assert_allclose(m["twist"]["std"], twists[split == "train"].std(axis=0), atol=1e-6)
    assert table.schema.field("vx").type == "float" and table.schema.field("stamp_ns").type == "int64"
    assert not np.isnan(table.column("pose_x").to_numpy()).any()
    assert m["recorded_seconds"] == pytest.approx(m["frames"] / 30, abs=0.05)


def test_a_re_slice_of_the_same_rows_keeps_the_content_digest(session: RecordResult, tmp_path: Path) -> None:
    """Slicing 0.3 min again beside another length rewrites the manifest's provenance (time, config), not its
    rows: the manifest hash changes, `content_sha256` (what a run's checkpoint ties it to) does not."""
    (alone,), _ = _slice([session.path], tmp_path / "a", (0.3,))
    (beside, longer), _ = _slice([session.path], tmp_path / "b", (0.3, 0.5))
    a, b = Shard(alone.path), Shard(beside.path)
    assert a.manifest["files"] == b.manifest["files"]  # the Parquet bytes are written deterministically
    assert a.manifest_sha256 != b.manifest_sha256 and a.content_sha256 == b.content_sha256
    assert Shard(longer.path).content_sha256 != b.content_sha256


def test_slice_counts_paused_time_as_demo_time(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    # Button on for frames 0-29, off for 30-59 (repositioning), on again from 60.
    path = ros2_mcap(session_id="a" * 32, button=[(0, True), (30, False), (60, True)])
    (shard,), _ = _slice([path], tmp_path / "out", (2.49 / 60,))  # 2.49 s of demo clock: up to frame 74
    assert shard.images == 30 + 15
    assert shard.recorded_s == pytest.approx(45 / 30)


def test_idle_time_between_inputs_counts_up_to_max_gap(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    a = ros2_mcap(session_id="a" * 32, button=[(0, True)], start_ns=1000 * S)
    b = ros2_mcap(session_id="b" * 32, button=[(0, True)], start_ns=1000 * S + 3 * S + 500 * S)
    shards, _ = _slice([b, a], tmp_path / "out", (4 / 60, 5.51 / 60), max_gap_s=2.0)  # input order does not matter
    # a's frames span 0-2.97 s of demo clock; b starts 2 s later (its 500 s gap capped at --max-gap), at 4.97 s.
    assert [s.images for s in shards] == [90, 90 + 17]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("image_type", ["rgb8", "bgr8", "mono8"])
def test_rosbag2_without_button_uses_every_frame(
    rosbag2_dir: Callable[..., Path], tmp_path: Path, storage: str, image_type: str
) -> None:
    bag = rosbag2_dir(storage=storage, image_type=image_type, twist_type="bare")
    (shard,), _ = _slice([bag], tmp_path / "out", (1.0,))
    assert shard.images == 90
    table = Shard(shard.path).table(["image", "vx"])
    assert all(img[:2] == b"\xff\xd8" for img in table.column("image").to_pylist())  # JPEG-encoded on the way in
    np.testing.assert_allclose(table.column("vx").to_numpy(), 0.01 * np.arange(90), atol=1e-6)


def test_bare_ros2_mcap_slices_like_its_rosbag2_twin(
    ros2_mcap: Callable[..., Path], rosbag2_dir: Callable[..., Path], tmp_path: Path
) -> None:
    (a,), _ = _slice([ros2_mcap()], tmp_path / "a", (1.0,))
    (b,), _ = _slice([rosbag2_dir()], tmp_path / "b", (1.0,))
    ta, tb = Shard(a.path).table(), Shard(b.path).table()
    assert ta.column("image").to_pylist() == tb.column("image").to_pylist()
    assert ta.column("stamp_ns").to_pylist() == tb.column("stamp_ns").to_pylist()


def test_ambiguous_topics_list_the_candidates(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    path = ros2_mcap(extra_twist_topic=True)
    with pytest.raises(DatasetError, match=r"several twist topics.*/cmd_vel, /other_twist"):
        _slice([path], tmp_path / "out", (1.0,))
    (shard,), _ = _slice([path], tmp_path / "out", (1.0,), twist_topic="/other_twist")
    assert shard.images == 90
    with pytest.raises(DatasetError, match=r"no image topic '/nope'; usable topics: /cam/image"):
        _slice([path], tmp_path / "out2", (1.0,), image_topic="/nope")


def test_fps_keeps_that_many_images_per_recorded_second(session: RecordResult, tmp_path: Path) -> None:
    (full,), _ = _slice([session.path], tmp_path / "all", (0.6,))
    (ten,), _ = _slice([session.path], tmp_path / "ten", (0.6,), fps=10.0)
    assert ten.images == pytest.approx(full.images / 3, abs=full.demos + 1)
    assert ten.recorded_s == full.recorded_s


def test_refuses_to_overwrite_without_force(session: RecordResult, tmp_path: Path) -> None:
    (shard,), _ = _slice([session.path], tmp_path, (0.3,))
    before = (shard.path / "manifest.json").read_text()
    with pytest.raises(DatasetError, match="--force"):
        _slice([session.path], tmp_path, (0.3,), fps=5.0)
    assert (shard.path / "manifest.json").read_text() == before
    (stale := tmp_path / ".cup-0.3.tmp-dead").mkdir()
    (again,), _ = _slice([session.path], tmp_path, (0.3,), fps=5.0, force=True)
    assert json.loads((again.path / "manifest.json").read_text())["config"]["fps"] == 5.0
    assert not stale.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["cup-0.3"]


def test_parquet_files_are_plain_parquet(session: RecordResult, tmp_path: Path) -> None:
    (shard,), _ = _slice([session.path], tmp_path, (0.3,))
    files = sorted(shard.path.glob("part-*.parquet"))
    assert files and sum(pq.ParquetFile(f).metadata.num_rows for f in files) == shard.images
