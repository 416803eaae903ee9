"""`demotape view DIR` of a deploy run and of a study (the lab's views), and views of every kind opened together
keeping their own layouts."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from rerun.chunk import RrdReader

from demotape.lab import DeployConfig, LabError, deploy, view
from demotape.player import ReplayConfig, replay
from demotape.recorder import RecordResult
from tests._rrd import RERUN
from tests._rrd import rows as _rows
from tests._rrd import static_text as _static_text
from tests._rrd import verify as _verify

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
