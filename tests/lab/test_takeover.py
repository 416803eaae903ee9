"""Takeover during deployment (HG-DAgger): the operator's corrections are recorded in the deploy session,
sliced as demonstrations with exact counts, aggregated into a shard and weighted in training."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from demotape.dataset import DatasetError, Shard, ShardDataset, SliceConfig, slice_sessions
from demotape.lab import DeployConfig, deploy, run_trial
from demotape.lab.poses import DEFAULT_POSES
from demotape.recorder import topics
from demotape.trainer import Policy
from tests._mcap import read_topics


def _state_per_tick(msgs: dict[str, list[tuple[int, Any]]], topic: str) -> list[bool]:
    """A Bool topic written on change (and at 1 Hz) as its value at every tick."""
    ticks = [t for t, _ in msgs[topics.ROBOT_TWIST.name]]
    changes = msgs[topic]
    out, k, value = [], 0, False
    for t in ticks:
        while k < len(changes) and changes[k][0] <= t:
            value = bool(changes[k][1].data)
            k += 1
        out.append(value)
    return out


@pytest.fixture(scope="module")
def teacher_run(policy_path: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("takeover")
    poses = out / "poses.json"
    poses.write_text(json.dumps([DEFAULT_POSES[0].to_dict(), DEFAULT_POSES[5].to_dict()]))
    config = DeployConfig(
        policy=policy_path, out_dir=out, trials=1, poses=poses, timeout_s=12.0, camera_size=64, takeover="teacher"
    )
    return deploy(config)


def test_the_teacher_takes_over_and_its_corrections_are_recorded(teacher_run: dict[str, Any]) -> None:
    overall = teacher_run["overall"]
    assert overall["takeovers"] >= 1 and overall["takeover_s"] > 0  # a 5-step policy drifts: the teacher steps in
    for trial in teacher_run["trials"]:
        msgs = read_topics(Path(trial["path"]))
        taken = _state_per_tick(msgs, topics.INTERVENTION.name)
        recording = _state_per_tick(msgs, topics.RECORDING.name)
        assert taken == recording  # a correction is recorded exactly while the operator drives
        assert sum(taken) == round(trial["takeover_s"] * 30)
        assert len(msgs[topics.POLICY_TWIST.name]) == trial["steps"]  # the policy keeps running beside it
        teleop = np.array(
            [[m.twist.linear.x, m.twist.linear.y, m.twist.linear.z] for _, m in msgs[topics.TELEOP_TWIST.name]]
        )
        assert not np.any(teleop[~np.array(taken)])  # the operator's twist is zero while the policy drives
        kinds = [json.loads(m.data)["kind"] for _, m in msgs[topics.EVENTS.name]]
        assert kinds.count("takeover_start") == trial["takeovers"]


def test_slice_picks_up_the_corrections_with_exact_counts(teacher_run: dict[str, Any], tmp_path: Path) -> None:
    paths = tuple(Path(t["path"]) for t in teacher_run["trials"] if t["takeovers"])
    (summary,) = slice_sessions(SliceConfig(paths, tmp_path, (10.0,), val_fraction=0))
    expected = sum(sum(_state_per_tick(read_topics(p), topics.RECORDING.name)) for p in paths)
    assert summary.images == expected
    shard = Shard(summary.path)
    assert shard.manifest["corrections"]["frames"] == expected
    assert set(shard.table(["origin"]).column("origin").to_pylist()) == {"correction"}
    with pytest.raises(DatasetError, match="no-corrections"):
        slice_sessions(SliceConfig(paths, tmp_path / "none", (10.0,), corrections=False))


def test_extend_aggregates_and_the_weight_repeats_corrections(
    teacher_run: dict[str, Any], shard: Path, tmp_path: Path
) -> None:
    paths = tuple(Path(t["path"]) for t in teacher_run["trials"] if t["takeovers"])
    (summary,) = slice_sessions(SliceConfig(paths, tmp_path, name="dagger-1", extend=shard, val_fraction=0))
    base, new = Shard(shard), Shard(summary.path)
    table = new.table(["origin", "demo_clock_ns"])
    origin = np.array(table.column("origin").to_pylist())
    n_corr = int((origin == "correction").sum())
    assert new.manifest["frames"] == base.manifest["frames"] + n_corr and n_corr > 0
    assert (origin[: base.manifest["frames"]] == "demo").all()
    clock = table.column("demo_clock_ns").to_numpy()
    assert clock[base.manifest["frames"] :].min() > clock[: base.manifest["frames"]].max()
    assert new.manifest["demo_minutes"] == pytest.approx(
        base.manifest["demo_minutes"] + new.manifest["corrections"]["recorded_seconds"] / 60
    )
    new.verify()
    plain = len(ShardDataset(new, "train", 64))
    assert len(ShardDataset(new, "train", 64, correction_weight=3)) == plain + 2 * n_corr
    assert pq.read_schema(new.files[0]).field("origin").type == "string"


def test_a_scripted_gamepad_takeover_is_recorded_tick_for_tick(policy_path: Path, tmp_path: Path) -> None:
    pytest.importorskip("sdl2", reason="needs pysdl2 and pysdl2-dll")
    from tests.robot.test_teleop import ScriptedPad

    hold = [("button", "leftshoulder", True), ("button", "rightshoulder", True), ("axis", "leftx", 0.5)]
    release = [("button", "leftshoulder", False), ("button", "rightshoulder", False), ("axis", "leftx", 0.0)]
    pad = ScriptedPad({10: hold, 40: release})
    config = DeployConfig(
        policy=policy_path,
        out_dir=tmp_path,
        trials=1,
        timeout_s=3.0,
        camera_size=64,
        takeover="gamepad",
        realtime=False,
    )
    try:
        result = run_trial(config, Policy.load(policy_path), DEFAULT_POSES[0], 0, device=pad)
    finally:
        pad.close()
    msgs = read_topics(result.path)
    taken = _state_per_tick(msgs, topics.INTERVENTION.name)
    assert [i for i, v in enumerate(taken) if v] == list(range(10, 40))
    assert result.takeovers == 1 and result.takeover_s == pytest.approx(1.0)
    vx = [m.twist.linear.x for _, m in msgs[topics.TELEOP_TWIST.name]]
    assert all(v > 0 for v in vx[10:40]) and not any(vx[:10]) and not any(vx[40:])
    (summary,) = slice_sessions(SliceConfig((result.path,), tmp_path / "shards", (1.0,), val_fraction=0))
    assert summary.images == 30
