"""`view` of a session with the sensors beyond the wrist camera: every camera a Pinhole at its recorded pose with
its own frames at their own stamps, the wrench sample for sample as plots and an arrow at the tool, the gripper's
command and opening; read back from the verified .rrd and checked against the MCAP read independently."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rerun.chunk import RrdReader

from demotape.player import PlayerError, load_session, view
from demotape.player.rr import new_recording
from demotape.player.sensors import FORCE_ARROW_M_PER_N, layout, wrench_path
from demotape.player.view import log_session
from demotape.recorder import RecordResult
from demotape.robot.types import WRENCH_AXES
from tests._rrd import components, rows, verify
from tests._sensors import SCENE_CAMERA, wrench_at
from tests.player._rig import GRIPPER, HAND_CAMERA, with_gripper_output


def _messages(path: Path, topic: str) -> list[tuple[int, Any]]:
    """(header stamp [ns], message) of one topic, decoded by mcap-ros2-support, in stamp order."""
    out = []
    with open(path, "rb") as f:
        for _, _, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=[topic]):
            stamp = msg.header.stamp if hasattr(msg, "header") else None
            out.append((0 if stamp is None else stamp.sec * 10**9 + stamp.nanosec, msg))
    return sorted(out, key=lambda m: m[0])


def _timed(path: Path, entity: str, component: str) -> tuple[np.ndarray, list[Any]]:
    """(session_time stamps [ns], values) of one entity's temporal component, in time order."""
    stamps: list[int] = []
    values: list[Any] = []
    for chunk in RrdReader(path).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == entity and component in batch.schema.names and "session_time" in batch.schema.names:
            stamps += [int(t.value) for t in batch.column("session_time").to_pylist()]
            values += batch.column(component).to_pylist()
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps, dtype=np.int64)[order], [values[i] for i in order]


def _wrench_row(msg: Any) -> list[float]:
    w = msg.wrench
    return [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]


def _static(path: Path, entity: str, component: str) -> np.ndarray:
    (value,) = components(path, entity)[component]
    return np.asarray(value, dtype=np.float64)


def test_a_sensor_session_views_every_sensor_at_its_own_stamps(sensor_session: Path, tmp_path: Path) -> None:
    out = view(sensor_session, save=tmp_path / "s.rrd")
    assert out is not None
    verify(out)
    # The world-fixed camera: at its pose in the base frame, the intrinsics of its camera_info, each frame once.
    frames = _messages(sensor_session, "/camera/scene/image/compressed")
    assert len(frames) >= 290  # 15 Hz over 20 s
    stamps, blobs = _timed(out, "/world/cameras/scene/image", "EncodedImage:blob")
    assert stamps.tolist() == [t for t, _ in frames]
    assert bytes(np.asarray(blobs[7][0], dtype=np.uint8)) == bytes(frames[7][1].data)
    np.testing.assert_allclose(_static(out, "/world/cameras/scene", "Transform3D:translation"), [SCENE_CAMERA.position])
    quat = SCENE_CAMERA.optical_quat_xyzw()
    np.testing.assert_allclose(_static(out, "/world/cameras/scene", "Transform3D:quaternion"), [quat], atol=1e-7)
    intrinsics = np.asarray(_messages(sensor_session, "/camera/scene/camera_info")[0][1].k).reshape(3, 3)
    pinhole = _static(out, "/world/cameras/scene", "Pinhole:image_from_camera").reshape(3, 3).T  # column-major
    np.testing.assert_allclose(pinhole, intrinsics, rtol=1e-6)
    np.testing.assert_allclose(_static(out, "/world/cameras/scene", "Pinhole:resolution"), [[96, 72]])
    # The wrench: every sample at its own stamp on the plot of its axis, named with its unit; the force arrow.
    wrench = _messages(sensor_session, "/wrench")
    assert len(wrench) >= 19.9 * 125  # 125 Hz over the 600 ticks (20 s) of the session
    expected = np.array([_wrench_row(m) for _, m in wrench])
    t0 = wrench[0][0]
    for k, axis in enumerate(WRENCH_AXES):
        stamps, values = _timed(out, "/" + wrench_path(axis), "Scalars:scalars")
        assert stamps.tolist() == [t for t, _ in wrench], axis
        np.testing.assert_allclose(np.ravel(values), expected[:, k], rtol=1e-6, atol=1e-9)
        unit = "N" if k < 3 else "N m"
        assert components(out, "/" + wrench_path(axis))["SeriesLines:names"] == [[f"{axis} [{unit}]"]]
    assert [wrench_path(a) for a in ("fz", "tz")] == ["wrench/force_N/fz", "wrench/torque_Nm/tz"]
    # The fixture's known values: the recorded wrench is wrench_at(t) at each sample's time.
    np.testing.assert_allclose(expected[100], wrench_at((wrench[100][0] - t0) / 1e9), atol=1e-9)
    stamps, vectors = _timed(out, "/world/ee/wrench", "Arrows3D:vectors")
    assert stamps.tolist() == [t for t, _ in wrench]
    np.testing.assert_allclose(np.reshape(vectors, (-1, 3)), expected[:, :3] * FORCE_ARROW_M_PER_N, atol=1e-7)
    _, origins = _timed(out, "/world/ee/wrench", "Arrows3D:origins")  # ending at the flange: no tool
    np.testing.assert_allclose(np.reshape(origins, (-1, 3)) + np.reshape(vectors, (-1, 3)), 0.0, atol=1e-7)
    # The gripper: its command and opening per tick.
    for entity, topic in (("/gripper/command", "/gripper/command"), ("/gripper/opening_m", "/gripper/state")):
        recorded = _messages(sensor_session, topic)
        stamps, values = _timed(out, entity, "Scalars:scalars")
        assert len(stamps) == len(recorded) >= 100, entity
    _, opening = _timed(out, "/gripper/opening_m", "Scalars:scalars")
    np.testing.assert_allclose(
        np.ravel(opening),
        [m.position[0] for _, m in _messages(sensor_session, "/gripper/state")],
    )


def test_a_flange_camera_rides_on_the_flange_and_a_gripper_is_drawn_at_the_tool(
    rig_session: Path, tmp_path: Path
) -> None:
    out = view(rig_session, save=tmp_path / "rig.rrd")
    assert out is not None
    verify(out)
    logged = rows(out)
    # Under world/ee: Rerun composes its pose in the flange frame with the recorded flange pose.
    assert logged["/world/ee/cameras/hand"] == 2 and not [e for e in logged if e.startswith("/world/cameras")]
    assert logged["/world/ee/cameras/hand/image"] == len(_messages(rig_session, "/camera/hand/image/compressed"))
    hand = "/world/ee/cameras/hand"
    np.testing.assert_allclose(_static(out, hand, "Transform3D:translation"), [HAND_CAMERA.position])
    quat = HAND_CAMERA.optical_quat_xyzw()
    np.testing.assert_allclose(_static(out, hand, "Transform3D:quaternion"), [quat], atol=1e-7)
    # The arrow ends at the tool's tip; the fingers stand either side of it, as far apart as the opening.
    _, origins = _timed(out, "/world/ee/wrench", "Arrows3D:origins")
    _, vectors = _timed(out, "/world/ee/wrench", "Arrows3D:vectors")
    ends = np.reshape(origins, (-1, 3)) + np.reshape(vectors, (-1, 3))
    np.testing.assert_allclose(ends, np.tile([0, 0, GRIPPER.length], (len(ends), 1)), atol=1e-6)
    np.testing.assert_allclose(_static(out, "/world/ee/tool", "Cylinders3D:lengths"), [GRIPPER.length], atol=1e-7)
    openings = [m.position[0] for _, m in _messages(rig_session, "/gripper/state")]
    _, centers = _timed(out, "/world/ee/tool/fingers", "Boxes3D:centers")
    assert len(centers) == len(openings)
    (half,) = components(out, "/world/ee/tool/fingers")["Boxes3D:half_sizes"]
    thick = 2 * np.asarray(half)[0, 0]
    for row, opening in ((centers[5], openings[5]), (centers[-1], openings[-1])):
        left, right = np.asarray(row)
        assert right[0] - left[0] - thick == pytest.approx(opening, abs=1e-6)  # the gap between the fingers
        assert left[2] == right[2] < GRIPPER.length


def test_a_session_without_the_sensors_views_as_before(record: Callable[..., RecordResult], tmp_path: Path) -> None:
    result = record(minutes=2 / 60)
    session = load_session(result.path)
    assert not layout(session) and not session.cameras and session.wrench is None
    out = view(result.path, save=tmp_path / "plain.rrd")
    assert out is not None
    logged = rows(out)
    sensor_roots = ("/wrench", "/gripper", "/cameras", "/world/cameras", "/world/ee/cameras", "/world/ee/wrench")
    assert not [e for e in logged if e.startswith(sensor_roots) or e.startswith("/world/ee/tool")]


def test_a_camera_pose_that_does_not_read_is_one_line_naming_the_key(sensor_session: Path, tmp_path: Path) -> None:
    session = load_session(sensor_session)
    assert session.cameras["scene"].spec is not None
    session.cameras["scene"].spec["position"] = [1.1, 0.0]
    rec = new_recording("session", "bad")
    rec.save(str(tmp_path / "bad.rrd"))
    with pytest.raises(PlayerError, match=r"`cameras` metadata: camera scene's position must be 3 finite numbers"):
        log_session(rec, session)
    rec.disconnect()


def _views(path: Path) -> dict[str, tuple[str, str]]:
    """The saved blueprint's views: display name -> (kind, origin)."""
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    views = {}
    for chunk in reader.store(store=blueprint).stream().to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in batch.schema.names:
            (name,) = batch.column("ViewBlueprint:display_name").to_pylist()[0]
            (kind,) = batch.column("ViewBlueprint:class_identifier").to_pylist()[0]
            (origin,) = batch.column("ViewBlueprint:space_origin").to_pylist()[0]
            views[name] = (kind, origin)
    return views


def test_the_layout_shows_each_camera_the_wrench_axes_with_units_and_the_gripper(
    sensor_session: Path, tmp_path: Path
) -> None:
    out = view(sensor_session, save=tmp_path / "s.rrd")
    assert out is not None
    views = _views(out)
    assert views["wrist camera"] == ("2D", "world/ee/camera") and views["scene camera"] == ("2D", "world/cameras/scene")
    for axis in WRENCH_AXES:
        unit = "N" if axis.startswith("f") else "N m"
        assert views[f"{axis} [{unit}]"] == ("TimeSeries", wrench_path(axis)), axis
    assert views["gripper command [1]"] == ("TimeSeries", "gripper/command")
    assert views["gripper opening [m]"] == ("TimeSeries", "gripper/opening_m")
    assert views["vx [m/s]"] == ("TimeSeries", "twist/vx") and views["world"] == ("3D", "world")


def test_a_camera_without_frames_and_a_wrench_with_nan_still_view(sensor_session: Path, tmp_path: Path) -> None:
    session = load_session(sensor_session)
    scene = session.cameras["scene"]
    scene.stamps, scene.images, scene.info = scene.stamps[:0], [], None  # it never sent a frame
    assert session.wrench is not None
    session.wrench.values[10:20] = np.nan  # samples that did not read
    rec = new_recording("session", "degenerate")
    rec.save(str(tmp_path / "d.rrd"))
    log_session(rec, session)
    rec.flush()
    rec.disconnect()
    verify(tmp_path / "d.rrd")
    logged = rows(tmp_path / "d.rrd")
    assert logged["/world/cameras/scene"] == 2 and "/world/cameras/scene/image" not in logged  # placed, no frames
    # The intrinsics from the metadata's size and field of view when no camera_info came.
    pinhole = _static(tmp_path / "d.rrd", "/world/cameras/scene", "Pinhole:image_from_camera").reshape(3, 3).T
    fx, fy, cx, cy = SCENE_CAMERA.intrinsics()
    np.testing.assert_allclose(pinhole, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], rtol=1e-6)
    _, fz = _timed(tmp_path / "d.rrd", "/wrench/force_N/fz", "Scalars:scalars")
    assert np.isnan(np.ravel(fz)[10:20]).all() and np.isfinite(np.ravel(fz)[20:]).all()


def test_a_gripper_policy_s_command_is_plotted_beside_the_recorded_one(
    sensor_session: Path, policy_path: Path, tmp_path: Path
) -> None:
    gripper = with_gripper_output(policy_path, tmp_path / "gripper.pt")
    out = view(sensor_session, policy_path=gripper, save=tmp_path / "g.rrd")
    assert out is not None
    verify(out)
    frames = len(load_session(sensor_session).images)
    _, command = _timed(out, "/gripper/command/policy", "Scalars:scalars")
    values = np.ravel(command)
    assert len(values) == frames and ((values > 0) & (values < 1)).all()  # a sigmoid, one per camera frame
    assert "/gripper/command" in rows(out)  # the recorded command, the same plot (its origin) as the policy's
    plain = view(sensor_session, policy_path=policy_path, save=tmp_path / "p.rrd")
    assert plain is not None and "/gripper/command/policy" not in rows(plain)
