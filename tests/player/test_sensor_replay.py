"""`replay` and the live view on sessions with the sensors beyond the wrist camera: a 6-D policy replays against
the teacher on such a session (the report says what it compared and which sensors it left out), and a live view
of a recording with them streams every sensor while the loop runs."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from demotape.player import ReplayConfig, load_session, replay
from demotape.player.live import LiveView
from demotape.player.replay import teacher_frames
from demotape.recorder.loop import LoopConfig
from demotape.recorder.plan import SessionPlan, task_workspace
from demotape.robot import ScriptedTeacher, SimConfig, TeacherSource, load_task
from tests._rrd import rows, verify
from tests._sensors import SCENE_CAMERA, SensorSim


def test_a_twist_policy_replays_on_a_sensor_session(sensor_session: Path, policy_path: Path, tmp_path: Path) -> None:
    result = replay(ReplayConfig((sensor_session,), policy_path, tmp_path / "out"))
    report = json.loads(result.report_path.read_text())
    frames, _, _ = teacher_frames(load_session(sensor_session))
    assert report["frames"] == len(frames) > 0 and set(report["mae"]) == {"vx", "vy", "vz", "wx", "wy", "wz"}
    assert "/teleop/twist" in report["compared"] and "twist" in report["compared"]
    assert report["not_compared"] == [
        "/camera/scene/image/compressed",
        "/gripper/command",
        "/gripper/state",
        "/wrench",
    ]
    verify(result.rrd_path)


def test_a_live_view_streams_the_sensors_of_a_recording(tmp_path: Path) -> None:
    task = replace(load_task("cup"), cameras=(SCENE_CAMERA,))
    live = LiveView("serve", "sensors", grpc_port=0, web_port=0, task=task.to_dict(), batch=10)
    live.rec.save(str(tmp_path / "live.rrd"))  # what it streams, to a file instead of the gRPC server
    workspace = task_workspace(task, None)
    config = SimConfig(camera_width=64, camera_height=64)
    with SensorSim(config, start_ns=time.time_ns(), task=task) as sim:
        teacher = ScriptedTeacher(sim, workspace, task.goal, task.teacher_config(), seed=0)
        plan = SessionPlan.new(tmp_path, "teleop").for_sim(sim, workspace, 0)
        done = plan.run(sim, TeacherSource(teacher), workspace, LoopConfig(60), observer=live)
    live.close()
    live.rec.disconnect()
    assert done.path.exists() and live.ticks == 60
    verify(tmp_path / "live.rrd")
    logged = rows(tmp_path / "live.rrd")
    session = load_session(done.path)
    assert session.wrench is not None and session.gripper_opening is not None
    # One row per sample, frame and tick (and the static row that names and colours each series).
    assert logged["/wrench/force_N/fz"] == len(session.wrench.stamps) + 1
    assert logged["/world/ee/wrench"] == len(session.wrench.stamps) + 1  # + its origin and look
    assert logged["/world/cameras/scene/image"] == len(session.cameras["scene"].images) >= 25
    assert logged["/world/cameras/scene"] == 2  # its pose and its Pinhole, from the task spec
    assert logged["/gripper/opening_m"] == len(session.gripper_opening.stamps) + 1
    assert np.all(np.diff(session.wrench.stamps) > 0)
