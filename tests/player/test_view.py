"""`view`: .rrd files that rerun verifies, with one row per message on the blueprint's entities, the arm where the
joint states put it, an application id per kind of view, and the deploy and study directory views."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rerun.chunk import RrdReader

from demotape.player import DeployConfig, PlayerError, ReplayConfig, deploy, load_session, replay, view
from demotape.player._rr import new_recording
from demotape.player.view import TWIST_AXES, log_static, log_tick
from demotape.recorder import RecordResult
from demotape.recorder.info import inspect_mcap
from demotape.robot.kinematics import ARM_BODIES, arm_geoms, link_poses

RERUN = Path(sys.executable).parent / "rerun"
POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "far", "offset": [0.2, 0.1, 0.1], "tilt": [0, 15]}]'


def _rows(path: Path) -> Counter[str]:
    rows: Counter[str] = Counter()
    for chunk in RrdReader(path).store().stream().to_chunks():
        rows[chunk.entity_path] += chunk.num_rows
    return rows


def _verify(path: Path) -> None:
    verify = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def _static_text(path: Path, entity: str) -> str:
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path == entity:
            value = chunk.to_record_batch().column("TextDocument:text").to_pylist()[0]
            return str(value[0] if isinstance(value, list) else value)
    raise AssertionError(f"no {entity} in {path}")


@pytest.fixture(scope="module")
def deploy_dir(policy_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    poses = tmp_path_factory.mktemp("view-poses") / "poses.json"
    poses.write_text(POSES)
    out = tmp_path_factory.mktemp("view-deploy") / "run"
    deploy(DeployConfig(policy_path, out, trials=2, poses=poses, timeout_s=1.0, camera_size=64))
    return out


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
    assert data.ee_pose is not None and data.joints is not None and data.cup is not None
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
            cup=data.cup.values[0],
            recording=True,
        )
    rec.flush()
    rec.disconnect()
    _verify(tmp_path / "live.rrd")
    live = _rows(tmp_path / "live.rrd")
    bulk = _rows(view(session.path, save=tmp_path / "bulk.rrd"))
    assert set(live) <= set(bulk), set(live) - set(bulk)
    assert live["/world/ee/camera/image"] == 3 and live["/world/arm/link3"] == 3 and live["/twist/wz/teleop"] == 4


def _origins(path: Path, store: Any) -> set[str]:
    out = set()
    for chunk in RrdReader(path).stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in batch.schema.names:
            out |= {v for row in batch.column("ViewBlueprint:space_origin").to_pylist() for v in (row or [])}
    return out


def test_views_of_different_kinds_opened_together_keep_their_own_layouts(
    session: RecordResult, policy_path: Path, deploy_dir: Path, tmp_path: Path
) -> None:
    files = [
        view(session.path, save=tmp_path / "session.rrd"),
        replay(ReplayConfig((session.path,), policy_path, tmp_path / "replay")).rrd_path,
        view(deploy_dir, save=tmp_path / "deploy.rrd"),
    ]
    for path in files:
        _verify(path)
    # What one viewer holds with the three files open: `rerun rrd merge` puts their stores side by side.
    merged = tmp_path / "all.rrd"
    with open(merged, "wb") as f:
        subprocess.run([RERUN, "rrd", "merge", *map(str, files)], stdout=f, check=True, timeout=120)
    reader = RrdReader(merged)
    apps = {r.application_id: r for r in reader.recordings()}
    assert set(apps) == {"demotape-session", "demotape-replay", "demotape-deploy"}
    blueprints = {b.application_id: b for b in reader.blueprints()}
    assert set(blueprints) == set(apps)  # one layout per kind: none is replaced by another's
    for app, bp in blueprints.items():
        entities = {c.entity_path.lstrip("/") for c in reader.stream(store=apps[app]).to_chunks()}
        origins = _origins(merged, bp)
        assert origins, app
        for origin in origins:  # every view of a layout shows something of its own recording
            assert any(e == origin or e.startswith(origin.rstrip("/") + "/") for e in entities), (app, origin)


def test_view_of_a_deploy_run_shows_every_trial_failures_first(deploy_dir: Path, tmp_path: Path) -> None:
    report = json.loads((deploy_dir / "report.json").read_text())
    moved = tmp_path / "moved"
    shutil.copytree(deploy_dir, moved)
    for t in report["trials"]:  # as if the run had been moved: the report's paths lead nowhere
        t["path"] = str(tmp_path / "gone" / Path(t["path"]).name)
    (moved / "report.json").write_text(json.dumps(report))
    out = view(moved, save=tmp_path / "d.rrd")
    assert out is not None
    _verify(out)
    rows = _rows(out)
    labels = [f"{t['pose']}-{t['trial']}" for t in report["trials"]]
    assert {e.split("/")[4] for e in rows if e.startswith("/deploy/world/trials/")} == set(labels)
    for t, label in zip(report["trials"], labels, strict=True):
        assert rows[f"/deploy/world/trials/{label}/now"] == t["steps"] + 1  # a position per tick + the style
        assert rows[f"/deploy/offset/{label}"] == t["steps"] + 1
    table = _static_text(out, "/deploy/table")
    lines = [line for line in table.splitlines() if line.startswith("| ") and "-" in line.split("|")[1]]
    assert len(lines) == len(labels)
    outcomes = ["FAILURE" in line for line in lines]
    assert outcomes == sorted(outcomes, reverse=True)  # failures first
    assert f"{sum(t['success'] for t in report['trials'])} of {len(labels)} trials" in table
    (bp,) = RrdReader(out).blueprints()
    assert bp.application_id == "demotape-deploy"


def test_view_of_a_study_shows_its_curve_and_each_shards_trials(deploy_dir: Path, tmp_path: Path) -> None:
    study = tmp_path / "study"
    for name in ("cup-1", "cup-2"):
        shutil.copytree(deploy_dir, study / "deploy" / name / "seed-0" / "default")
    rows = [{"name": n, "minutes": m, "images": 10, "seeds": [{"seed": 0}]} for n, m in (("cup-1", 1), ("cup-2", 2))]
    (study / "results.json").write_text(json.dumps({"rows": rows}))
    (study / "results.md").write_text("# a study\n")
    out = view(study, save=tmp_path / "st.rrd")
    assert out is not None
    _verify(out)
    entities = _rows(out)
    trials = len(json.loads((deploy_dir / "report.json").read_text())["trials"])
    for name in ("cup-1", "cup-2"):
        assert (
            len({e for e in entities if e.startswith(f"/study/{name}/world/trials/") and e.count("/") == 5}) == trials
        )
        assert "s0-near-0" in _static_text(out, f"/study/{name}/table")
    assert _static_text(out, "/study/results") == "# a study\n"
    (bp,) = RrdReader(out).blueprints()
    assert bp.application_id == "demotape-experiment"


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
    with pytest.raises(PlayerError, match="neither a deploy run"):
        view(tmp_path, save=tmp_path / "d.rrd")


def test_the_cli_saves_a_directorys_view_beside_it(deploy_dir: Path, tmp_path: Path) -> None:
    run = tmp_path / "run-0.3"  # a dot in the name is not a suffix to replace
    shutil.copytree(deploy_dir, run)
    done = subprocess.run(
        [sys.executable, "-m", "demotape", "view", str(run)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(tmp_path / "run-0.3.rrd")
    _verify(tmp_path / "run-0.3.rrd")
