"""The 3-D scene draws the session's task: every object's boxes, cylinders and spheres from its `task_spec`, the
target placed (and turned) by /world/cup_pose, the cup for sessions that carry no task."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demotape.player import PlayerError, view
from demotape.recorder import RecordResult
from tests._rrd import components, rows, verify
from tests._tasks import side_task, write_task_session


def _first(path: Path, entity: str, component: str) -> np.ndarray:
    return np.asarray(components(path, entity)[component][0], dtype=np.float64)


def test_a_view_of_a_non_cup_task_logs_its_objects(tmp_path: Path) -> None:
    task = side_task()
    out = view(write_task_session(tmp_path / "side.mcap", task, target_yaw_deg=30.0), save=tmp_path / "side.rrd")
    assert out is not None
    verify(out)
    logged = rows(out)
    parts = {
        "/world/cup": ("body", "marker"),  # the goal's target: the shelf
        "/world/objects/ball": ("body", "dot"),
        "/world/objects/can": ("body", "lid"),
    }
    for obj, names in parts.items():
        assert all(logged[f"{obj}/{n}"] == 1 for n in names), obj
    assert not [e for e in logged if e.startswith("/world/objects/shelf")]
    np.testing.assert_allclose(_first(out, "/world/cup/body", "Boxes3D:half_sizes"), [[0.05, 0.15, 0.15]], atol=1e-7)
    np.testing.assert_allclose(_first(out, "/world/cup/body", "Boxes3D:centers"), [[0.0, 0.0, 0.15]], atol=1e-7)
    np.testing.assert_allclose(_first(out, "/world/cup/marker", "Ellipsoids3D:half_sizes"), [[0.02] * 3], atol=1e-7)
    np.testing.assert_allclose(_first(out, "/world/objects/can/lid", "Cylinders3D:lengths"), [0.004], atol=1e-7)
    np.testing.assert_allclose(_first(out, "/world/objects/can/lid", "Cylinders3D:radii"), [0.028], atol=1e-7)
    # The other objects stand where the spec puts them; the target where its recorded pose does, turned.
    np.testing.assert_allclose(_first(out, "/world/objects/ball", "Transform3D:translation"), [[0.4, 0.25, 0.0]])
    np.testing.assert_allclose(_first(out, "/world/cup", "Transform3D:translation"), [[0.55, 0.0, 0.0]], atol=1e-7)
    half = np.radians(30.0) / 2
    quat = _first(out, "/world/cup", "Transform3D:quaternion")
    np.testing.assert_allclose(quat, [[0.0, 0.0, np.sin(half), np.cos(half)]], atol=1e-7)


def test_a_session_without_a_task_spec_draws_the_cup(session: RecordResult, tmp_path: Path) -> None:
    out = view(session.path, save=tmp_path / "cup.rrd")
    assert out is not None
    body = components(out, "/world/cup/body")
    assert body["Cylinders3D:radii"] == [[pytest.approx(0.04)]] and body["Cylinders3D:lengths"] == [
        [pytest.approx(0.1)]
    ]
    assert rows(out)["/world/cup/inside"] == 1  # the cup task's dark inside, a part of its spec
    assert not [e for e in rows(out) if e.startswith("/world/objects")]


def test_a_session_whose_task_spec_does_not_read_is_refused(tmp_path: Path) -> None:
    path = write_task_session(tmp_path / "bad.mcap", side_task())
    data = path.read_bytes().replace(b'"max_tilt_deg": 10.0', b'"max_tilt_deg": 99.0')
    path.write_bytes(data)
    with pytest.raises(PlayerError, match="stored task is not usable"):
        view(path, save=tmp_path / "bad.rrd")


def test_a_live_view_refuses_a_task_that_does_not_read_before_it_serves() -> None:
    from demotape.player.live import LiveView

    spec = side_task().to_dict()
    spec["goal"]["max_tilt_deg"] = 99.0
    with pytest.raises(PlayerError, match="stored task is not usable"):
        LiveView("serve", "bad", task=spec)
