"""The sim's wrist force/torque sensor: a known load reads right (a held mass, the tool pressed on the table
against MuJoCo's own contact forces), the tool's weight is compensated in every orientation, and the sensor's
errors (bias, drift, noise, saturation) and rates are as specified."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from demotape.robot import SimConfig, SimRobot, Twist, load_task
from demotape.robot.geometry import rotvec_to_matrix
from demotape.robot.sim.physics import steps_at
from demotape.robot.task.rig import ToolSpec, WrenchSpec
from demotape.robot.task.spec import Part, SceneObject, Task

SMALL = SimConfig(camera_width=32, camera_height=32)
QUIET = WrenchSpec(noise_force=0.0, noise_torque=0.0)
G = 9.81


def task_with(tool: ToolSpec, wrench: WrenchSpec = QUIET, extra: tuple[SceneObject, ...] = ()) -> Task:
    cup = load_task("cup")
    return dataclasses.replace(cup, physics="dynamic", tool=tool, wrench=wrench, objects=(*cup.objects, *extra))


def settle(sim: SimRobot, ticks: int, twist: Twist | None = None) -> np.ndarray:
    """Runs `ticks` ticks; the wrench samples of the last tick, as an array."""
    for _ in range(ticks):
        sim.observe()
        sim.command(twist or Twist())
    return np.array([s.wrench.as_array() for s in sim.observe().wrench])


def test_a_mass_held_in_the_gripper_reads_its_weight_along_the_flanges_z() -> None:
    block = SceneObject(
        "block", (Part("body", "box", (0.04, 0.04, 0.04), (0, 0, 0.02), (0.2, 0.3, 0.9, 1)),), (0.6, 0.2)
    )
    block = dataclasses.replace(block, mass=0.5)
    with SimRobot(SMALL, task=task_with(ToolSpec("gripper", length=0.12), extra=(block,))) as sim:
        rot = sim.ee_rotation()  # the flange looking straight down: its +z is down
        axis = rot @ [0, 0.05, 0]  # the gripper's axis, 5 cm along the flange's y
        sim.set_joints(sim.solve_ik(np.array([0.6, 0.2, 0.125]) - axis, rot))  # fingertips 5 mm over the table
        settle(sim, 5)
        sim.grip(1.0)
        settle(sim, 10)
        settle(sim, 20, Twist(0, 0, -0.05))  # lift it 3 cm
        samples = settle(sim, 20)
        assert sim.object_pose("block")[0][2] > 0.02 and 0.03 < sim.observe().gripper < 0.05
    force = samples.mean(axis=0)[:3]
    assert force[2] == pytest.approx(0.5 * G, rel=0.02)  # the load pulls the tool down: +z in tool0
    assert np.hypot(force[0], force[1]) < 0.02 * 0.5 * G


def contact_wrench_in_tool0(sim: SimRobot) -> np.ndarray:
    """The sum of MuJoCo's contact forces on the tool (mj_contactForce), in tool0, torque about its origin."""
    import mujoco

    m, d = sim.model, sim.data
    tool = m.body("tool").id
    site = m.site("ft").id
    force, torque, local = np.zeros(3), np.zeros(3), np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        on = [m.geom_bodyid[g] == tool or m.body_parentid[m.geom_bodyid[g]] == tool for g in (c.geom1, c.geom2)]
        if on[0] == on[1]:
            continue
        mujoco.mj_contactForce(m, d, i, local)
        f = c.frame.reshape(3, 3).T @ local[:3] * (1.0 if on[1] else -1.0)  # on geom2 from geom1
        force += f
        torque += np.cross(c.pos - d.site_xpos[site], f)
    rot = d.site_xmat[site].reshape(3, 3)
    return np.concatenate([rot.T @ force, rot.T @ torque])


@pytest.mark.parametrize("kind", ["probe", "pusher"])
def test_the_tool_pressed_on_the_table_reads_the_sum_of_mujocos_contact_forces(kind: str) -> None:
    with SimRobot(SMALL, task=task_with(ToolSpec(kind, length=0.12))) as sim:
        rot = sim.ee_rotation()
        sim.set_joints(sim.solve_ik(np.array([0.45, 0.25, 0.125]), rot))  # the tip 5 mm over the table
        for _ in range(200):
            settle(sim, 1, Twist(0, 0, 0.02))
            if np.linalg.norm(sim.physics.contact_wrench()[:3]) > 20.0:
                break
        last = settle(sim, 20)[-1]  # held still: statics
        reading, contacts = sim.physics.sensor.true_wrench(), contact_wrench_in_tool0(sim)
    assert 8.0 < np.linalg.norm(contacts[:3]) < 45.0
    assert np.linalg.norm(reading[:3] - contacts[:3]) < 0.02 * np.linalg.norm(contacts[:3])
    assert np.linalg.norm(reading[3:] - contacts[3:]) < 0.02 * np.linalg.norm(contacts[3:]) + 1e-3
    assert reading[2] < 0 and last[2] < 0  # the table pushes the tool back along the flange's -z
    assert np.linalg.norm(last[:3] - contacts[:3]) < 0.05 * np.linalg.norm(contacts[:3])


@pytest.mark.parametrize("kind", ["probe", "gripper"])
def test_at_rest_in_free_space_the_tools_weight_is_compensated_in_any_orientation(kind: str) -> None:
    with SimRobot(SMALL, task=task_with(ToolSpec(kind, mass=0.8))) as sim:
        home = sim.ee_rotation()
        for rotvec in ((0, 0, 0), (0.7, 0, 0), (0, -1.2, 0), (1.0, 1.0, 0.5), (math.pi / 2, 0, 0)):
            rot = rotvec_to_matrix(np.array(rotvec, dtype=np.float64)) @ home
            sim.set_joints(sim.solve_ik(np.array([0.45, 0.0, 0.4]), rot))
            samples = settle(sim, 15)
            raw = sim.data.sensordata[:3]
            assert np.linalg.norm(raw) == pytest.approx(0.8 * G, rel=0.01)  # MuJoCo's sensor carries the tool
            assert np.abs(samples[:, :3]).max() < 0.05 and np.abs(samples[:, 3:]).max() < 0.01


def test_bias_and_drift_add_on_the_session_clock_and_the_range_saturates() -> None:
    spec = dataclasses.replace(QUIET, bias=(1.0, -2.0, 3.0, 0.1, 0.0, -0.2), drift=(60.0, 0, 0, 0, 0, 0))
    start = 5_000_000_000
    with SimRobot(SMALL, start_ns=start, task=task_with(ToolSpec("probe"), spec)) as sim:
        samples = []
        for _ in range(60):
            samples.extend(sim.observe().wrench)
            sim.command(Twist())
    minutes = np.array([(s.stamp_ns - start) / 60e9 for s in samples])
    values = np.array([s.wrench.as_array() for s in samples])
    expected = np.array(spec.bias) + np.outer(minutes, spec.drift)  # 60 N/min: 1 N a second of session time
    assert np.abs(values[-30:] - expected[-30:]).max() < 0.02
    with SimRobot(
        SMALL, task=task_with(ToolSpec("probe"), dataclasses.replace(QUIET, bias=(80.0, 0, 0, 0, 0, -30.0)))
    ) as sim:
        sample = settle(sim, 3)[-1]
    assert sample[0] == 50.0 and sample[5] == -10.0  # the UR e-Series' range: 50 N, 10 N m


def test_the_noise_is_white_seeded_and_of_the_given_spread() -> None:
    spec = WrenchSpec(noise_force=0.5, noise_torque=0.02)
    runs = []
    for seed in (3, 3, 4):
        with SimRobot(SMALL, task=task_with(ToolSpec("probe"), spec), seed=seed) as sim:
            values = []
            for _ in range(40):
                values.extend(s.wrench.as_array() for s in sim.observe().wrench)
                sim.command(Twist())
            runs.append(np.array(values))
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])
    noise = (runs[0] - runs[2]) / math.sqrt(2)  # the same physics under both seeds: the noise alone
    std = noise.std(axis=0)
    assert np.allclose(std[:3], 0.5, rtol=0.15) and np.allclose(std[3:], 0.02, rtol=0.15)
    for axis in range(6):
        assert abs(np.corrcoef(noise[:-1, axis], noise[1:, axis])[0, 1]) < 0.2  # white


@pytest.mark.parametrize("rate", [125.0, 250.0, 500.0])
def test_samples_come_at_the_sensors_rate_stamped_with_their_physics_steps_time(rate: float) -> None:
    with SimRobot(SMALL, start_ns=7, task=task_with(ToolSpec("probe"), WrenchSpec(rate_hz=rate))) as sim:
        assert sim.has_wrench and sim.wrench_spec is not None and sim.wrench_spec.rate_hz == rate
        stamps: list[int] = []
        for _ in range(30):
            obs = sim.observe()
            assert all(s.stamp_ns <= obs.stamp_ns for s in obs.wrench)  # none from the future
            assert all(s.stamp_ns > p for s in obs.wrench for p in stamps[-1:])  # none twice
            stamps.extend(s.stamp_ns for s in obs.wrench)
            sim.command(Twist())
    gaps = set(np.diff(stamps).tolist())
    every = round(500 / rate)  # physics steps a sample
    assert gaps == {round(1e9 / rate)} and stamps[0] == 7 and len(stamps) == (steps_at(29, 30.0) - 1) // every + 1
