"""`ShardManifest`: a shard's manifest.json typed, read and written back unchanged, old manifests too."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from demotape.dataset import DatasetError, Shard, ShardFile, ShardManifest, SliceConfig, slice_sessions
from demotape.recorder import RecordResult

# Keys manifests gained after the first format 1 writer (shards sliced before them have none of them).
LATER_KEYS = ("task", "corrections", "scenes", "extends")


def _stored(shard: Path) -> str:
    return (shard / "manifest.json").read_text()


def test_a_real_manifest_reads_back_and_writes_the_same_bytes(shard: Path) -> None:
    raw = json.loads(_stored(shard))
    meta = ShardManifest.from_dict(raw)
    assert meta.to_dict() == raw and json.dumps(meta.to_dict(), indent=2) + "\n" == _stored(shard)  # key order too
    read = Shard(shard)
    assert read.meta == meta and read.manifest == raw
    assert meta.frames == raw["frames"] == meta.frames_train + meta.frames_val and meta.name == shard.name
    assert meta.files == tuple(ShardFile(**f) for f in raw["files"])
    assert meta.twist_std == tuple(raw["twist"]["std"]) and meta.demos == len(raw["split"]["train_demos"]) + len(
        raw["split"]["val_demos"]
    )
    assert meta.task is not None and meta.corrections is not None and meta.scenes is None and meta.extends is None


def test_an_extended_and_a_varied_shard_write_their_later_keys_in_place(
    session: RecordResult, record: Callable[..., RecordResult], tmp_path: Path, shard: Path
) -> None:
    (ext,) = slice_sessions(SliceConfig((session.path,), tmp_path, name="ext", extend=shard, val_fraction=0.0))
    varied = record(minutes=0.25, task="cup-varied")
    (cv,) = slice_sessions(SliceConfig((varied.path,), tmp_path, (1.0,), name="cv"))
    for path, key in ((ext.path, "extends"), (cv.path, "scenes")):
        raw = json.loads(_stored(path))
        assert key in raw and json.dumps(ShardManifest.from_dict(raw).to_dict(), indent=2) + "\n" == _stored(path)
        assert list(raw)[-2:] == [key, "files"]


def test_a_manifest_from_before_the_later_keys_round_trips_and_reads(shard: Path, tmp_path: Path) -> None:
    old = tmp_path / "old"
    shutil.copytree(shard, old)
    raw = json.loads(_stored(old))
    for key in LATER_KEYS:
        raw.pop(key, None)
    (old / "manifest.json").write_text(json.dumps(raw, indent=2) + "\n")
    meta = ShardManifest.from_dict(raw)
    assert all(getattr(meta, key) is None for key in LATER_KEYS)
    assert meta.to_dict() == raw and list(meta.to_dict()) == list(raw)
    read = Shard(old, verify=True)
    assert read.task().name == "cup" and read.summary()["frames"] == raw["frames"]


def test_keys_of_a_later_writer_are_kept_and_a_missing_key_is_refused(shard: Path, tmp_path: Path) -> None:
    raw = {**json.loads(_stored(shard)), "lidar": {"topic": "/scan"}}
    meta = ShardManifest.from_dict(raw)
    assert meta.extra == {"lidar": {"topic": "/scan"}} and meta.to_dict() == raw
    broken = tmp_path / "broken"
    shutil.copytree(shard, broken)
    del raw["split"]
    (broken / "manifest.json").write_text(json.dumps(raw))
    with pytest.raises(DatasetError, match="lacks 'split': tampered or truncated"):
        Shard(broken)
