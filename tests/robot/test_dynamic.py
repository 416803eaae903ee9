"""The dynamic world (`physics = "dynamic"`): its clock, the arm's servo, the objects, the tool, the gripper, the
wrist camera's view of the tool, the scripted teacher recording in it; and the kinematic world left as it was."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest

from demotape.recorder import RecordConfig, read_session, record_session
from demotape.recorder import session as session_module
from demotape.robot import SimConfig, SimRobot, Twist, load_task
from demotape.robot.errors import RobotError
from demotape.robot.sim import link_poses
from demotape.robot.sim._mjcf import world_mjcf
from demotape.robot.sim.physics import steps_at
from demotape.robot.task.rig import ToolSpec, WrenchSpec
from demotape.robot.task.spec import Task

SMALL = SimConfig(camera_width=32, camera_height=32)


def dynamic_cup(tool: ToolSpec | None = None) -> Task:
    """The cup task, dynamic, with a tool (a probe) and the default wrist sensor."""
    return dataclasses.replace(load_task("cup"), physics="dynamic", tool=tool or ToolSpec("probe"), wrench=WrenchSpec())


def test_a_tick_steps_until_the_sim_time_reaches_the_ticks_time_without_drift() -> None:
    with SimRobot(SMALL, start_ns=1_000, task=dynamic_cup()) as sim:
        per_tick = []
        for k in range(1, 91):
            before = sim.physics.steps
            sim.command(Twist())
            per_tick.append(sim.physics.steps - before)
            # the tick's time on the session clock, reached by the physics' 2 ms steps and never passed by one
            tick_s = (sim.now_ns() - 1_000) / 1e9
            assert 0 <= sim.physics.steps * 0.002 - tick_s < 0.002
            assert sim.now_ns() == 1_000 + round(k * 1e9 / 30)
    assert set(per_tick) == {16, 17} and sum(per_tick) == 1500  # 3 s at 500 Hz
    assert steps_at(30, 30.0) == 500 and steps_at(1, 30.0) == 17


def test_the_arm_follows_its_setpoint_within_a_millimetre_in_free_space() -> None:
    rng = np.random.default_rng(0)
    with SimRobot(SMALL, task=dynamic_cup()) as sim:
        errors, home = [], sim.ee_position().copy()
        for k in range(150):
            if k % 10 == 0:  # a new top-speed twist every third of a second
                twist = Twist.from_array(rng.uniform(-1, 1, 6) * [0.25, 0.25, 0.25, 1.0, 1.0, 1.0])
            if np.linalg.norm(sim.ee_position() - home) > 0.15:
                twist = Twist(*(sim.ee_rotation().T @ (home - sim.ee_position())))
            sim.command(twist)
            setpoint = link_poses(np.array([sim.physics._q_ref]))[0, -1, :3, 3]
            errors.append(float(np.linalg.norm(setpoint - sim.ee_position())))
        moved = float(np.linalg.norm(sim.ee_position() - home))
    assert max(errors) < 1e-3 and moved > 0.01


def test_a_commanded_twist_moves_the_arm_as_the_kinematic_sim_does() -> None:
    with SimRobot(SMALL, task=load_task("cup")) as kin, SimRobot(SMALL, task=dynamic_cup()) as dyn:
        p_kin, p_dyn = kin.ee_position().copy(), dyn.ee_position().copy()
        for _ in range(30):
            kin.command(Twist(0.1, 0, 0.05))
            dyn.command(Twist(0.1, 0, 0.05))
        # the same 11 cm, but the servo ramps up at the joint acceleration limit: a few mm behind
        assert np.linalg.norm((kin.ee_position() - p_kin) - (dyn.ee_position() - p_dyn)) < 0.01


def test_objects_fall_onto_the_table_and_the_teacher_can_still_move_them() -> None:
    with SimRobot(SMALL, task=dynamic_cup()) as sim:
        sim.place_target((0.5, -0.1), yaw_rad=0.3)
        for _ in range(15):
            sim.command(Twist())
        pos, yaw = sim.object_pose("cup")
        assert (
            np.allclose(pos[:2], (0.5, -0.1), atol=1e-4) and abs(pos[2]) < 1e-3 and yaw == pytest.approx(0.3, abs=1e-3)
        )
        assert np.allclose(sim.target_position(), pos) and sim.target_yaw() == pytest.approx(0.3, abs=1e-3)
        cup = sim.model.body("cup")
        assert cup.mass[0] == pytest.approx(0.2) and sim.model.body_mocapid[cup.id] == -1  # on a free joint


def test_the_probe_pushes_the_cup_across_the_table() -> None:
    with SimRobot(SMALL, task=dynamic_cup(ToolSpec("probe", length=0.2))) as sim:
        rot = sim.ee_rotation()  # looking down; the probe's axis is 5 cm along the flange's y from the flange's
        tip_offset = rot @ [0, 0.05, 0.2]
        sim.set_joints(sim.solve_ik(np.array([0.45, 0.1, 0.03]) - tip_offset, rot))  # the tip 3 cm over the table
        sim.place_target((0.45, 0.0))
        for _ in range(45):
            sim.command(Twist(*(rot.T @ [0, -0.1, 0])))
        pos, _ = sim.object_pose("cup")
        assert pos[1] < -0.03 and abs(pos[2]) < 0.01  # pushed along -y, still on the table


def test_a_kinematic_task_keeps_its_world_and_refuses_a_tool() -> None:
    cup = load_task("cup")
    # the world every kinematic cup session stores (its digest before #44)
    assert hashlib.sha256(world_mjcf(224, 224, 60.0, cup.objects).encode()).hexdigest()[:12] == "2956d132e91c"
    with SimRobot(SMALL, task=cup) as sim:
        assert not sim.has_wrench and not sim.has_gripper and sim.physics is None
        assert sim.observe().wrench == () and sim.observe().gripper is None
    with pytest.raises(RobotError, match=r"cup: a \[tool\] or \[wrench\] needs physics"):
        SimRobot(SMALL, task=dataclasses.replace(cup, tool=ToolSpec("probe")))


def test_the_gripper_opens_closes_and_reports_its_opening() -> None:
    tool = ToolSpec("gripper", stroke=0.08)
    with SimRobot(SMALL, task=dynamic_cup(tool)) as sim:
        assert sim.has_gripper
        for _ in range(10):
            sim.command(Twist())
        assert sim.observe().gripper == pytest.approx(0.08, abs=1e-3)  # 0: open, the whole stroke
        sim.grip(1.0)
        for _ in range(15):
            sim.command(Twist())
        assert sim.observe().gripper == pytest.approx(0.0, abs=1e-3)
        sim.grip(0.5)
        for _ in range(15):
            sim.command(Twist())
        assert sim.observe().gripper == pytest.approx(0.04, abs=1e-3)


@pytest.mark.parametrize("kind", ["probe", "pusher", "gripper"])
def test_the_wrist_camera_sees_the_tool_along_the_bottom_of_its_image_not_in_the_middle(kind: str) -> None:
    config = SimConfig(camera_width=96, camera_height=96)
    with SimRobot(config, task=dynamic_cup(ToolSpec(kind, rgba=(0.0, 1.0, 0.0, 1.0)))) as sim:
        sim.set_joints(sim.solve_ik(sim.ee_position(), sim.ee_rotation()))
        image = sim.render().astype(int)
    green = image[..., 1] - np.maximum(image[..., 0], image[..., 2]) > 40
    rows = np.nonzero(green.any(axis=1))[0]
    assert green.sum() > 20, "the tool is not in the image"
    assert rows.min() > 96 * 0.6 and not green[32:64, 32:64].any()  # the bottom strip; the middle is free


def test_the_scripted_teacher_records_demos_in_a_dynamic_cup_task(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    task = dynamic_cup(ToolSpec("probe"))
    monkeypatch.setattr(session_module, "load_task", lambda name: task)  # the task built here, not a file
    result = record_session(RecordConfig(out_dir=tmp_path, minutes=0.75, camera_size=32, seed=1))
    assert result.demos >= 1 and result.loop is not None and result.loop.stale_ticks == 0
    read = read_session(result.path)
    meta = read.records["demotape.session"]
    assert meta["physics"] == "dynamic" and "probe" in meta["tool"]
    wrench = read.topics["/wrench"]
    seconds = result.duration_s
    # every sample at its own 8 ms stamp, 125 a second, a probe at rest (reposition) reading ~0
    assert len(wrench.stamps) == pytest.approx(125 * seconds, abs=5)
    assert set(np.diff(wrench.stamps).tolist()) == {8_000_000}
    assert np.median(np.abs(wrench.values[:, :3])) < 0.5
