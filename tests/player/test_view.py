"""`view`: .rrd files that rerun verifies, with one row per message on the blueprint's entities, the arm where the
joint states put it, an application id per kind of view."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from demotape.player import PlayerError, load_session, view
from demotape.player.rr import new_recording
from demotape.player.view import TWIST_AXES, log_static, log_tick
from demotape.recorder import RecordResult
from demotape.recorder.info import inspect_mcap
from demotape.robot.sim.kinematics import ARM_BODIES, arm_geoms, link_poses
from tests._rrd import rows as _rows
from tests._rrd import verify as _verify


def test_view_saves_a_verified_rrd_with_every_message(session: RecordResult, tmp_path: Path) -> None:
    out = view(session.path, save=tmp_path / "s.rrd")
    assert out == tmp_path / "s.rrd" and not (tmp_path / "s.rrd.part").exists()
    _verify(out)
    rows = _rows(out)
    info = inspect_mcap(session.path)["topics"]
    n = session.frames
    assert rows["/world/ee/camera/image"] == info["/camera/image/compressed"]["count"] == n
    for source, topic in (("teleop", "/teleop/twist"), ("safety", "/safety/twist"), ("applied", "/robot/twist")):
        for axis in TWIST_AXES:  # one row per message (no gaps to break at 30 Hz) + the static name and colour
            assert rows[f"/twist/{axis}/{source}"] == info[topic]["count"] + 1, (axis, source)
    assert rows["/world/ee"] == info["/robot/ee_pose"]["count"]
    for body in ARM_BODIES:
        assert rows[f"/world/arm/{body}"] == info["/robot/joint_states"]["count"], body
    kinds = Counter(g.body for g in arm_geoms())
    assert sum(rows[e] for e in rows if e.startswith("/world/arm/") and e.count("/") == 4) == len(
        {(g.body, g.kind) for g in arm_geoms()}
    )  # one static entity per body and kind of geom
    assert set(kinds) == {"base", *ARM_BODIES}
    assert rows["/world/cup"] == info["/world/cup_pose"]["count"]
    assert rows["/recording"] == info["/teleop/recording"]["count"] + 1
    assert rows["/events"] == 2 * session.demos or rows["/events"] == 2 * session.demos - 1
    for static in (
        "/world/ee_trajectory",
        "/world/workspace/spheres",
        "/world/workspace/cylinders",
        "/world/workspace/planes",
        "/world/cup/body",
    ):
        assert rows[static] == 1, static
    assert rows["/world/ee/camera"] == 2  # its place on the flange and the Pinhole
    assert "/twist/vx/policy" in rows and rows["/twist/vx/policy"] == 1  # the style only: no policy given
    (bp,) = RrdReader(out).blueprints()
    assert bp.application_id == "demotape-session"


def test_the_arm_from_the_joint_states_ends_at_the_recorded_flange(session: RecordResult) -> None:
    data = load_session(session.path)
    assert data.joints is not None and data.ee_pose is not None
    flange = link_poses(data.joints.values)[:, -1, :3, 3]
    np.testing.assert_array_equal(data.joints.stamps, data.ee_pose.stamps)
    np.testing.assert_allclose(flange, data.ee_pose.values[:, :3], atol=1e-6)


def test_view_without_the_arm_logs_no_arm(session: RecordResult, tmp_path: Path) -> None:
    rows = _rows(view(session.path, save=tmp_path / "s.rrd", arm=False))
    assert not [e for e in rows if e.startswith("/world/arm")]
    assert rows["/world/ee"] == session.frames


def test_view_with_a_policy_adds_its_twist_per_frame(session: RecordResult, policy_path: Path, tmp_path: Path) -> None:
    rows = _rows(view(session.path, policy_path=policy_path, save=tmp_path / "p.rrd"))
    assert all(rows[f"/twist/{a}/policy"] == session.frames + 1 for a in TWIST_AXES)


def test_every_twist_source_has_its_own_colour(tmp_path: Path) -> None:
    rec = new_recording("session", "colours")
    rec.save(str(tmp_path / "colours.rrd"))
    log_static(rec, {}, (64, 64), arm=False)
    rec.flush()
    rec.disconnect()
    colours: dict[str, set[tuple[int, int, int]]] = {}
    for chunk in RrdReader(tmp_path / "colours.rrd").store().stream().to_chunks():
        if chunk.entity_path.startswith("/twist/"):
            (packed,) = np.ravel(chunk.to_record_batch().column("SeriesLines:colors").to_pylist())
            rgb = ((packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255)  # packed as 0xRRGGBBAA
            colours.setdefault(chunk.entity_path.rsplit("/", 1)[1], set()).add(rgb)
    assert set(colours) == {"teleop", "safety", "applied", "policy"}
    assert all(len(c) == 1 for c in colours.values()), colours  # one colour per source on every axis
    rgbs = [np.array(next(iter(c)), dtype=float) for c in colours.values()]
    # Far enough apart to tell two thin lines apart, not merely unequal.
    assert min(np.linalg.norm(a - b) for i, a in enumerate(rgbs) for b in rgbs[i + 1 :]) > 60, colours


def test_a_live_logger_logs_the_session_views_entities(session: RecordResult, tmp_path: Path) -> None:
    data = load_session(session.path)
    assert data.ee_pose is not None and data.joints is not None and data.target is not None
    rec = new_recording("session", "live")
    rec.save(str(tmp_path / "live.rrd"))
    log_static(rec, data.metadata, (224, 224))
    for k in range(3):
        log_tick(
            rec,
            int(data.image_stamps[k]),
            k,
            image_jpeg=data.images[k],
            twists={name: s.values[k] for name, s in data.twists.items()},
            ee_pose=data.ee_pose.values[k],
            joints=data.joints.values[k],
            target=data.target.values[0],
            recording=True,
        )
    rec.flush()
    rec.disconnect()
    _verify(tmp_path / "live.rrd")
    live = _rows(tmp_path / "live.rrd")
    bulk = _rows(view(session.path, save=tmp_path / "bulk.rrd"))
    assert set(live) <= set(bulk), set(live) - set(bulk)
    assert live["/world/ee/camera/image"] == 3 and live["/world/arm/link3"] == 3 and live["/twist/wz/teleop"] == 4


def test_view_refuses_to_overwrite_and_reports_bad_inputs(session: RecordResult, tmp_path: Path) -> None:
    (tmp_path / "s.rrd").write_bytes(b"keep")
    with pytest.raises(PlayerError, match="exists"):
        view(session.path, save=tmp_path / "s.rrd")
    assert (tmp_path / "s.rrd").read_bytes() == b"keep"
    with pytest.raises(PlayerError, match="no such checkpoint"):
        view(session.path, policy_path=tmp_path / "none.pt", save=tmp_path / "t.rrd")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"garbage")
    with pytest.raises(PlayerError, match="not an MCAP"):
        load_session(bad)
