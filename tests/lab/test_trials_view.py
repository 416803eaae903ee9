"""`demotape view DIR` of a deploy run and of a study (the lab's views), and views of every kind opened together
keeping their own layouts."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rerun.chunk import RrdReader

from demotape.lab import DeployConfig, LabError, deploy, view
from demotape.player import ReplayConfig, replay
from demotape.recorder import RecordResult
from demotape.robot.task.load import Task
from tests._rrd import RERUN
from tests._rrd import components as _components
from tests._rrd import rows as _rows
from tests._rrd import static_text as _static_text
from tests._rrd import verify as _verify
from tests._tasks import side_task, write_task_session

POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "far", "offset": [0.2, 0.1, 0.1], "tilt": [0, 15]}]'


@pytest.fixture(scope="module")
def deploy_dir(policy_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    poses = tmp_path_factory.mktemp("view-poses") / "poses.json"
    poses.write_text(POSES)
    out = tmp_path_factory.mktemp("view-deploy") / "run"
    deploy(DeployConfig(policy_path, out, trials=2, poses=poses, timeout_s=1.0, camera_size=64))
    return out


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


def test_view_of_a_directory_that_is_neither_says_so(tmp_path: Path) -> None:
    with pytest.raises(LabError, match="neither a deploy run"):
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


def _task_run(folder: Path, task: Task, yaw_deg: float) -> dict[str, Any]:
    """A deploy run of `task` written in code: two trials of a few ticks closing in on the goal."""
    folder.mkdir()
    trials = []
    for k in range(2):
        path = write_task_session(folder / f"deploy-{k}.mcap", task, frames=8 + k, target_yaw_deg=yaw_deg)
        trials.append({"path": str(path), "pose": "p", "trial": k, "success": bool(k), "steps": 8 + k})
        trials[-1] |= {"final_offset_m": 0.01, "final_tilt_deg": 2.0, "time_to_goal_s": None}
    report = {"kind": "demotape.deploy", "config": {"policy": "run/model.pt"}, "trials": trials}
    (folder / "report.json").write_text(json.dumps(report))
    return report


def test_view_of_a_deploy_run_of_another_task_draws_its_objects_and_goal(tmp_path: Path) -> None:
    from demotape.robot import Pose, goal_error

    task, yaw = side_task(), 30.0
    _task_run(tmp_path / "run", task, yaw)
    out = view(tmp_path / "run", save=tmp_path / "run.rrd")
    assert out is not None
    _verify(out)
    rows = _rows(out)
    for entity in ("cup/body", "cup/marker", "objects/ball/body", "objects/can/lid", "goal", "goal/yaw"):
        assert rows[f"/deploy/world/{entity}"] == 1, entity
    # The goal region: along the view (the shelf's +x, turned 30 degrees), over the standoff range.
    target = np.array([0.55, 0.0, 0.0])
    frame = task.goal.frame(target, np.radians(yaw))
    region = _components(out, "/deploy/world/goal")
    np.testing.assert_allclose(region["Cylinders3D:centers"][0], [frame.point + frame.up * 0.21], atol=1e-6)
    assert region["Cylinders3D:lengths"][0] == [pytest.approx(0.18)]
    assert region["Cylinders3D:radii"][0] == [pytest.approx(0.03)]
    axis = _rotate_z(np.asarray(region["Cylinders3D:quaternions"][0][0]))
    np.testing.assert_allclose(axis, frame.up, atol=1e-6)
    # Each trial's offset from the goal's line of sight, as the goal test measures it.
    session = write_task_session(tmp_path / "again.mcap", task, frames=9, target_yaw_deg=yaw)
    path = _trial_positions(session)
    expected = [goal_error(Pose(*p, 0.0, 0.0, 0.0, 1.0), target, task.goal, np.radians(yaw)).offset_m for p in path]
    offsets = [v[0] for v in _components(out, "/deploy/offset/p-1")["Scalars:scalars"]]
    np.testing.assert_allclose(offsets, np.array(expected) * 100, atol=1e-4)
    assert offsets[-1] == pytest.approx(0.0, abs=1e-4)
    assert abs(offsets[0] - np.hypot(*(path[0] - target)[:2]) * 100) > 5  # not the cup's distance from its axis
    assert _components(out, "/deploy/offset/goal")["SeriesLines:names"] == [["goal 3 cm"]]


def _rotate_z(q: np.ndarray) -> np.ndarray:
    """+z turned by the quaternion (x, y, z, w)."""
    from demotape.robot.geometry import matrix_from_quat_xyzw

    return matrix_from_quat_xyzw(q)[:, 2]


def _trial_positions(path: Path) -> np.ndarray:
    from demotape.player import load_session

    pose = load_session(path).ee_pose
    assert pose is not None
    return pose.values[:, :3]
