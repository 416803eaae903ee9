"""`replay`: report.json agrees with an independent computation from the files it wrote and read."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from demotape.player import PlayerError, ReplayConfig, replay
from demotape.recorder import RecordResult
from demotape.trainer import Policy
from tests.player._rig import with_gripper_output


def _read(path: Path, topics: list[str]) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = {t: [] for t in topics}
    with open(path, "rb") as f:
        for _, channel, message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=topics
        ):
            out[channel.topic].append((message.log_time, msg))
    return out


def _vec(msg: object) -> list[float]:
    t = msg.twist  # type: ignore[attr-defined]
    return [t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z]


def test_report_matches_an_independent_computation(session: RecordResult, policy_path: Path, tmp_path: Path) -> None:
    result = replay(ReplayConfig((session.path,), policy_path, tmp_path / "out", window_s=1.0, top=3))
    report = json.loads(result.report_path.read_text())
    assert report == json.loads(json.dumps(result.report))
    src = _read(session.path, ["/camera/image/compressed", "/teleop/twist", "/teleop/recording"])
    button = src["/teleop/recording"]
    images = [t for t, _ in src["/camera/image/compressed"]]
    recorded = [t for t in images if [m.data for tb, m in button if tb <= t][-1:] == [True]]
    teacher = {t: _vec(m) for t, m in src["/teleop/twist"]}
    policy = {t: _vec(m) for t, m in _read(result.mcap_path, ["/policy/twist"])["/policy/twist"]}
    assert sorted(policy) == recorded  # one policy twist per recorded frame, on the image's stamp
    a = np.array([teacher[t] for t in recorded])
    b = np.array([policy[t] for t in recorded])
    assert report["frames"] == len(recorded) == result.report["frames"]
    for k, axis in enumerate(("vx", "vy", "vz", "wx", "wy", "wz")):
        assert report["mae"][axis] == pytest.approx(np.abs(b[:, k] - a[:, k]).mean(), abs=1e-6)
        assert report["rmse"][axis] == pytest.approx(np.sqrt(((b[:, k] - a[:, k]) ** 2).mean()), abs=1e-6)
    moving = (np.linalg.norm(a[:, :3], axis=1) > 1e-9) & (np.linalg.norm(b[:, :3], axis=1) > 1e-9)
    cos = np.sum(a[moving, :3] * b[moving, :3], axis=1) / (
        np.linalg.norm(a[moving, :3], axis=1) * np.linalg.norm(b[moving, :3], axis=1)
    )
    assert report["cosine_linear"] == pytest.approx(cos.mean(), abs=1e-6)
    assert len(report["sessions"][0]["demos"]) == session.demos
    assert sum(d["frames"] for d in report["sessions"][0]["demos"]) == len(recorded)
    worst = report["worst_windows"]
    assert 1 <= len(worst) <= 3
    assert [w["mean_error"] for w in worst] == sorted((w["mean_error"] for w in worst), reverse=True)
    assert all(w["end_ns"] - w["start_ns"] < 1e9 for w in worst)


def test_replay_of_a_shard_validation_split(shard: Path, policy_path: Path, tmp_path: Path) -> None:
    result = replay(ReplayConfig((shard,), policy_path, tmp_path / "out"))
    manifest = json.loads((shard / "manifest.json").read_text())
    assert result.report["frames"] == manifest["frames_val"]
    assert result.rrd_path.exists() and result.mcap_path.exists()


def test_replay_refuses_to_overwrite_without_force(session: RecordResult, policy_path: Path, tmp_path: Path) -> None:
    config = ReplayConfig((session.path,), policy_path, tmp_path / "out")
    replay(config)
    with pytest.raises(PlayerError, match="--force"):
        replay(config)
    replay(ReplayConfig((session.path,), policy_path, tmp_path / "out", force=True))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["policy.mcap", "replay.rrd", "report.json"]


def _series(rrd: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [ns], values) of one scalar entity of an .rrd, in time order."""
    from rerun.chunk import RrdReader

    stamps, values = [], []
    for chunk in RrdReader(rrd).store().stream().to_chunks():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            stamps += [int(t.value) for t in batch.column("session_time")]
            values += [v[0] for v in batch.column("Scalars:scalars").to_pylist()]
    order = np.argsort(stamps, kind="stable")
    return np.array(stamps)[order], np.array(values, dtype=float)[order]


@pytest.mark.parametrize("source", ["teleop", "policy"])
def test_replay_series_have_no_sample_bridging_two_windows(
    session: RecordResult, policy_path: Path, tmp_path: Path, source: str
) -> None:
    from demotape.player import load_session

    result = replay(ReplayConfig((session.path,), policy_path, tmp_path / "out"))
    data = load_session(session.path)
    demo = dict(zip(data.image_stamps.tolist(), data.demo_index().tolist(), strict=True))
    frame = {int(t): k for k, t in enumerate(data.image_stamps)}
    assert session.demos > 1
    for entity in [f"/replay/{axis}/{source}" for axis in ("vx", "wz")] + ["/replay/error"]:
        stamps, values = _series(result.rrd_path, entity)
        finite = np.isfinite(values)
        assert finite.sum() == result.report["frames"], entity
        joined = 0
        for k in range(len(stamps) - 1):  # two neighbours in time that the plot joins by a line
            if finite[k] and finite[k + 1]:
                a, b = int(stamps[k]), int(stamps[k + 1])
                assert demo[a] == demo[b] and frame[b] - frame[a] <= 3, (entity, a, b)
                joined += 1
        assert joined >= result.report["frames"] - 2 * session.demos, entity  # lines inside each window remain


def test_a_shard_replay_draws_no_line_across_a_gap(shard: Path, policy_path: Path, tmp_path: Path) -> None:
    result = replay(ReplayConfig((shard,), policy_path, tmp_path / "out"))
    stamps, values = _series(result.rrd_path, "/replay/vy/teleop")
    finite = np.isfinite(values)
    assert finite.sum() == result.report["frames"]
    steps = np.diff(stamps)[finite[:-1] & finite[1:]]
    assert len(steps) and steps.max() <= 3 * np.median(steps)


def test_replay_legends_name_their_entities(session: RecordResult, policy_path: Path, tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    result = replay(ReplayConfig((session.path,), policy_path, tmp_path / "out"))
    names = {}
    for chunk in RrdReader(result.rrd_path).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        if chunk.is_static and "SeriesLines:names" in batch.schema.names:
            names[chunk.entity_path] = batch.column("SeriesLines:names").to_pylist()[0]
    for axis in ("vx", "vy", "vz", "wx", "wy", "wz"):
        for source in ("teleop", "policy"):
            assert names[f"/replay/{axis}/{source}"] == [source]  # the entity says teleop, so does the legend


def test_replay_of_a_policy_with_a_gripper_compares_its_twist(
    session: RecordResult, policy_path: Path, tmp_path: Path
) -> None:
    """A 7-output policy replays against the teacher's twist as the 6-output one does: the gripper command is not
    compared (the report and /policy/twist are the twist's alone)."""
    gripper = with_gripper_output(policy_path, tmp_path / "gripper.pt")
    assert Policy.load(gripper).outputs == 7
    plain = replay(ReplayConfig((session.path,), policy_path, tmp_path / "plain"))
    got = replay(ReplayConfig((session.path,), gripper, tmp_path / "gripper"))
    assert got.report["frames"] == plain.report["frames"] > 0
    for key in ("mae", "rmse"):
        assert got.report[key] == pytest.approx(plain.report[key], abs=1e-6)
    assert got.report["cosine_linear"] == pytest.approx(plain.report["cosine_linear"], abs=1e-6)
    twists = [_read(r.mcap_path, ["/policy/twist"])["/policy/twist"] for r in (plain, got)]
    assert [t for t, _ in twists[0]] == [t for t, _ in twists[1]]
    np.testing.assert_allclose([_vec(m) for _, m in twists[1]], [_vec(m) for _, m in twists[0]], atol=1e-6)
