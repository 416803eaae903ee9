"""`info` summarises demotape sessions and other writers' MCAP files, counting exactly what was written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.writer import CompressionType, Writer

from demotape.recorder import RecorderError, RecordResult
from demotape.recorder.info import inspect_mcap


def _foreign(path: Path, chunked: bool, compression: CompressionType, counts: dict[str, int]) -> Path:
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=chunked, compression=compression, chunk_size=2048)
        w.start(profile="", library="someone else")
        schema = w.register_schema("demo.Point", "jsonschema", b'{"type": "object"}')
        for i, (topic, n) in enumerate(counts.items()):
            cid = w.register_channel(topic, "json", schema if i else 0)  # the first one schemaless
            for k in range(n):
                t = 1_000_000_000 + k * 10_000_000
                w.add_message(cid, t, json.dumps({"k": k}).encode(), t)
        w.finish()
    return path


def test_info_of_a_session(session: RecordResult) -> None:
    info = inspect_mcap(session.path)
    assert info["complete"] and info["profile"] == "ros2"
    assert info["demos"] == session.demos
    assert info["recorded_s"] == pytest.approx(session.recorded_s, abs=0.05)
    assert info["duration_s"] == pytest.approx(session.duration_s - 1 / 30, abs=1e-6)
    cam = info["topics"]["/camera/image/compressed"]
    assert cam["count"] == session.frames
    assert cam["rate_hz"] == pytest.approx(30.0, rel=1e-6)
    assert cam["max_gap_s"] == pytest.approx(1 / 30, abs=1e-8)
    assert cam["schema"] == "sensor_msgs/msg/CompressedImage"
    assert info["metadata"]["demotape.session"]["kind"] == "teleop"
    json.dumps(info)  # JSON-able throughout


@pytest.mark.parametrize("chunked", [True, False], ids=["chunked", "unchunked"])
@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4, CompressionType.ZSTD])
def test_info_counts_foreign_files_exactly(tmp_path: Path, chunked: bool, compression: CompressionType) -> None:
    counts = {"/a": 37, "/b": 5, "/empty": 0}
    info = inspect_mcap(_foreign(tmp_path / "f.mcap", chunked, compression, counts))
    assert {t: v["count"] for t, v in info["topics"].items()} == counts
    assert info["demos"] is None and info["recorded_s"] is None
    assert info["topics"]["/a"]["schema"] is None
    assert info["topics"]["/b"]["schema"] == "demo.Point"
    assert info["topics"]["/a"]["rate_hz"] == pytest.approx(100.0)
    assert info["library"] == "someone else"


def test_info_reads_a_truncated_file_and_says_so(session: RecordResult, tmp_path: Path) -> None:
    data = session.path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    info = inspect_mcap(cut)
    assert not info["complete"] and "truncated" in info["reason"]
    assert 0 < info["topics"]["/camera/image/compressed"]["count"] < session.frames


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"", "empty file"), (b"garbage" * 10, "bad magic"), (b"\x89MCAP0\r\n", "without a footer")],
    ids=["empty", "garbage", "magic-only"],
)
def test_info_rejects_what_is_not_mcap(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(RecorderError, match=message):
        inspect_mcap(path)


def test_info_of_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match="no such file"):
        inspect_mcap(tmp_path / "nope.mcap")
