"""Bad slice inputs: each gives a one-line warning or error, never partial output, never a modified input."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path

import pytest

from demotape.dataset import DatasetError, Shard, SliceConfig, slice_sessions
from demotape.recorder import RecordResult


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(inputs: list[Path], out: Path, **kwargs: object) -> tuple[list, list[str]]:
    warnings: list[str] = []
    shards = slice_sessions(SliceConfig(tuple(inputs), out, (1.0,), **kwargs), warn=warnings.append)  # type: ignore[arg-type]
    assert all("\n" not in w for w in warnings)
    return shards, warnings


def test_truncated_session_uses_what_is_complete(session: RecordResult, tmp_path: Path) -> None:
    data = session.path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    (shard,), warnings = _run([cut], tmp_path / "out")
    assert any("truncated" in w for w in warnings)
    assert shard.images > 0


def test_nan_twists_are_dropped_and_counted(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    path = ros2_mcap(nan_twists=(3, 4, 50))
    (shard,), warnings = _run([path], tmp_path / "out")
    assert shard.images == 87 and shard.dropped == {"nonfinite_twist": 3}
    assert any("NaN" in w for w in warnings)


def test_corrupt_jpeg_is_dropped_and_counted(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    (shard,), warnings = _run([ros2_mcap(corrupt_images=(10,))], tmp_path / "out")
    assert shard.images == 89 and shard.dropped == {"bad_image": 1}
    assert any("JPEG" in w for w in warnings)


def test_stale_twists_leave_frames_unpaired(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    (shard,), _ = _run([ros2_mcap(skip_twists=tuple(range(20, 30)))], tmp_path / "out")
    # Without its own twist a frame pairs with the previous one while it is at most 100 ms old (3 frames).
    assert shard.dropped == {"no_twist": 7} and shard.images == 83


def test_non_monotonic_stamps_are_sorted_with_a_warning(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    (shard,), warnings = _run([ros2_mcap(swap=(5, 40))], tmp_path / "out")
    assert any("go backwards" in w for w in warnings)
    stamps = Shard(shard.path).table(["stamp_ns"]).column("stamp_ns").to_pylist()
    assert stamps == sorted(stamps) and shard.images == 90


@pytest.mark.parametrize(
    ("content", "needle"),
    [(b"", "empty file"), (b"not mcap at all", "bad magic")],
    ids=["empty", "garbage"],
)
def test_unreadable_input_is_an_error_and_writes_nothing(tmp_path: Path, content: bytes, needle: str) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    with pytest.raises(DatasetError, match=needle):
        _run([bad], tmp_path / "out")
    assert not (tmp_path / "out").exists()
    assert bad.read_bytes() == content


def test_nothing_usable_is_an_error(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    path = ros2_mcap(session_id="c" * 32, button=[(0, False)])  # the record button is never pressed
    before = _digest(path)
    with pytest.raises(DatasetError, match="no usable demo frames"):
        _run([path], tmp_path / "out")
    assert not (tmp_path / "out").exists() and _digest(path) == before


def test_missing_twist_topic_names_what_is_there(ros2_mcap: Callable[..., Path], tmp_path: Path) -> None:
    path = ros2_mcap()
    with pytest.raises(DatasetError, match=r"no twist topic '/teleop/twist'; usable topics: /cam/image"):
        _run([path], tmp_path / "out", twist_topic="/teleop/twist")


def test_missing_input(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such input"):
        _run([tmp_path / "nope.mcap"], tmp_path / "out")


def test_inputs_are_never_modified(session: RecordResult, tmp_path: Path) -> None:
    before = _digest(session.path)
    _run([session.path], tmp_path / "out")
    assert _digest(session.path) == before


def test_tampered_manifest_is_caught(session: RecordResult, tmp_path: Path) -> None:
    (shard,), _ = _run([session.path], tmp_path / "out")
    manifest = shard.path / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"frames": ', '"frames": 1', 1))
    with pytest.raises(DatasetError, match="manifest says"):
        Shard(shard.path, verify=True)
    manifest.write_text("{ not json")
    with pytest.raises(DatasetError, match="not valid JSON"):
        Shard(shard.path)
