"""`recover` salvages every complete message of a truncated file into a valid, indexed MCAP."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader as BagReader

from demotape.recorder import RecorderError, RecordResult
from demotape.recorder.info import inspect_mcap
from demotape.recorder.recover import default_output, recover


def _count_indexed(path: Path) -> int:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes  # a real index, read by index
        return sum(1 for _ in reader.iter_messages())


@pytest.mark.parametrize("fraction", [0.1, 0.37, 0.5, 0.93, 0.999])
def test_recover_keeps_the_readable_prefix(session: RecordResult, tmp_path: Path, fraction: float) -> None:
    data = session.path.read_bytes()
    broken = tmp_path / "broken.mcap.part"
    broken.write_bytes(data[: int(len(data) * fraction)])
    before = inspect_mcap(broken)
    report = recover(broken, tmp_path / "fixed.mcap")
    assert not report.source_complete and report.broke_at is not None and report.broke_at <= len(data) * fraction
    assert report.messages == before["message_count"] == _count_indexed(report.output)
    with BagReader(report.output) as bag:
        assert sum(1 for _ in bag.messages()) == report.messages
    fixed = inspect_mcap(report.output)
    assert fixed["complete"]
    assert fixed["metadata"]["demotape.session"] == before["metadata"]["demotape.session"]
    assert [a["name"] for a in fixed["attachments"]] == ["world.xml"]
    assert broken.read_bytes() == data[: int(len(data) * fraction)]  # the input is untouched


def test_recover_of_a_complete_file_keeps_everything(session: RecordResult, tmp_path: Path) -> None:
    report = recover(session.path, tmp_path / "copy.mcap")
    assert report.source_complete and report.broke_at is None
    assert report.messages == inspect_mcap(session.path)["message_count"]


def test_recover_refuses_to_overwrite_without_force(session: RecordResult, tmp_path: Path) -> None:
    out = tmp_path / "out.mcap"
    out.write_bytes(b"keep me")
    with pytest.raises(RecorderError, match="--force"):
        recover(session.path, out)
    assert out.read_bytes() == b"keep me"
    recover(session.path, out, force=True)
    assert inspect_mcap(out)["complete"]


def test_recover_rejects_non_mcap_and_leaves_no_output(tmp_path: Path) -> None:
    src = tmp_path / "junk.mcap"
    src.write_bytes(b"not an mcap at all")
    with pytest.raises(RecorderError, match="not a recoverable MCAP"):
        recover(src, tmp_path / "out.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.mcap"]


def test_default_output_names() -> None:
    assert default_output(Path("a/x.mcap.part")) == Path("a/x.mcap")
    assert default_output(Path("a/x.mcap")) == Path("a/x.recovered.mcap")
