"""`kinematics`: the DH chain on arrays agrees with the sim's MuJoCo bodies; the geoms are the sim's."""

from __future__ import annotations

import numpy as np

from demotape.robot import SimConfig, SimRobot
from demotape.robot.geometry import quat_xyzw_from_matrix
from demotape.robot.sim.kinematics import ARM_BODIES, arm_geoms, camera_offset_m, link_poses, quats_xyzw


def test_link_poses_match_the_sims_bodies_at_random_joints() -> None:
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (50, 6))
    poses = link_poses(q)
    with SimRobot(SimConfig(camera_width=32, camera_height=32)) as sim:
        for k in range(len(q)):
            sim.set_joints(q[k])
            for b, body in enumerate(ARM_BODIES):
                np.testing.assert_allclose(poses[k, b, :3, 3], sim.data.body(body).xpos, atol=1e-9)
                np.testing.assert_allclose(poses[k, b, :3, :3], sim.data.body(body).xmat.reshape(3, 3), atol=1e-9)


def test_bulk_quaternions_equal_the_one_at_a_time_conversion() -> None:
    rots = link_poses(np.random.default_rng(1).uniform(-3, 3, (200, 6)))[:, :, :3, :3].reshape(-1, 3, 3)
    expected = np.array([quat_xyzw_from_matrix(r) for r in rots])
    np.testing.assert_allclose(quats_xyzw(rots), expected, atol=1e-12)


def test_arm_geoms_are_the_sims_link_housings_capsules_and_flange() -> None:
    geoms = arm_geoms()
    kinds = [(g.body, g.kind) for g in geoms]
    assert kinds.count(("flange", "box")) == 1 and ("base", "cylinder") in kinds
    for body in ARM_BODIES[:-1]:
        assert (body, "cylinder") in kinds  # every link has its joint housing
    assert sum(k == "capsule" for _, k in kinds) == 6  # one link body per DH row (all six have a length)
    assert all(abs(np.linalg.norm(g.quat) - 1) < 1e-9 for g in geoms)
    assert camera_offset_m() == (0.0, 0.0, 0.031)
