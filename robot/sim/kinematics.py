"""The arm's forward kinematics on arrays of joint states, and its geoms as the sim draws them.

Both serve views of recorded sessions: a real robot's session has joint states but no sim state, and the
same joint states put the sim's geoms where the sim would have drawn them. Poses are in the robot base
frame; quaternions are (x, y, z, w).
"""

from __future__ import annotations

from functools import cache
from typing import Any, NamedTuple

import numpy as np

from ..arm import UR5E_DH
from ..types import FloatArray
from ._mjcf import world_mjcf

# The bodies whose poses `link_poses` returns, in order: the six links (each turned by its joint) and the
# flange (UR "tool0"). The base is the identity.
ARM_BODIES: tuple[str, ...] = ("link1", "link2", "link3", "link4", "link5", "link6", "flange")


class Geom(NamedTuple):
    """One primitive geom of the arm in its body's frame.

    Attributes:
        body: "base" or one of ARM_BODIES.
        kind: "cylinder" (along its z), "capsule" (along its z) or "box".
        size: cylinder and capsule (radius, half-length) [m]; box half-sizes (x, y, z) [m].
        pos: the geom's centre in the body frame [m].
        quat: its orientation in the body frame (x, y, z, w).
        rgba: colour, 0-1 per channel.
    """

    body: str
    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]


def link_poses(joints: FloatArray) -> FloatArray:
    """Base-frame poses of the arm's bodies for each row of joint positions.

    The UR standard DH chain the sim's MJCF is built from: body i turns by q_i about its own z; body i+1 sits
    at Tz(d_i) Tx(a_i) Rx(alpha_i) in body i.

    Args:
        joints: N x 6 joint positions [rad], UR joint order.

    Returns:
        N x 7 x 4 x 4 homogeneous transforms of ARM_BODIES [m].
    """
    q = np.asarray(joints, dtype=np.float64).reshape(-1, len(UR5E_DH))
    n = len(q)
    out = np.empty((n, len(ARM_BODIES), 4, 4))
    pose = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for i, row in enumerate(UR5E_DH):
        pose = pose @ _rot_z(q[:, i])
        out[:, i] = pose
        pose = pose @ _dh_offset(row.a, row.d, row.alpha)
    out[:, -1] = pose
    return out


def _rot_z(theta: FloatArray) -> FloatArray:
    c, s = np.cos(theta), np.sin(theta)
    m = np.zeros((len(theta), 4, 4))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
    m[:, 2, 2] = m[:, 3, 3] = 1.0
    return m


def _dh_offset(a: float, d: float, alpha: float) -> FloatArray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0, 0, a], [0, c, -s, 0], [0, s, c, d], [0, 0, 0, 1.0]])


def quats_xyzw(rotations: FloatArray) -> FloatArray:
    """(x, y, z, w) quaternions of a stack of 3 x 3 rotations (... x 3 x 3 -> ... x 4), w >= 0."""
    r = np.asarray(rotations, dtype=np.float64)
    return _quats(r.reshape(-1, 3, 3)).reshape(*r.shape[:-2], 4)


def _quats(m: FloatArray) -> FloatArray:
    """Vectorised `quat_xyzw_from_matrix` (Shepperd: the largest of x, y, z, w is solved for first)."""
    t = np.stack(
        [
            1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2],
            1 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2],
            1 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2],
            1 + m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2],
        ],
        axis=1,
    )
    k = np.argmax(t, axis=1)
    q = np.empty((len(m), 4))
    s = np.sqrt(np.maximum(t[np.arange(len(m)), k], 1e-12)) * 2
    d = {
        0: (s / 4, (m[:, 0, 1] + m[:, 1, 0]) / s, (m[:, 0, 2] + m[:, 2, 0]) / s, (m[:, 2, 1] - m[:, 1, 2]) / s),
        1: ((m[:, 0, 1] + m[:, 1, 0]) / s, s / 4, (m[:, 1, 2] + m[:, 2, 1]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s),
        2: ((m[:, 0, 2] + m[:, 2, 0]) / s, (m[:, 1, 2] + m[:, 2, 1]) / s, s / 4, (m[:, 1, 0] - m[:, 0, 1]) / s),
        3: ((m[:, 2, 1] - m[:, 1, 2]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s, (m[:, 1, 0] - m[:, 0, 1]) / s, s / 4),
    }
    for case, parts in d.items():
        sel = k == case
        q[sel] = np.stack(parts, axis=1)[sel]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    return q


@cache
def _model() -> Any:
    from .robot import _import_mujoco

    return _import_mujoco().MjModel.from_xml_string(world_mjcf(64, 64))


def camera_offset_m() -> tuple[float, float, float]:
    """Where the eye-in-hand camera sits in the flange frame [m] (its axes are the flange's)."""
    pos = _model().camera("eye_in_hand").pos
    return (float(pos[0]), float(pos[1]), float(pos[2]))


@cache
def arm_geoms() -> tuple[Geom, ...]:
    """The arm's geoms (base, links, flange) as the sim's compiled MuJoCo model holds them."""
    from .robot import _import_mujoco

    mj = _import_mujoco()
    model = _model()
    bodies = ("base", *ARM_BODIES)
    kinds = {int(mj.mjtGeom.mjGEOM_CYLINDER): "cylinder", int(mj.mjtGeom.mjGEOM_CAPSULE): "capsule"}
    kinds[int(mj.mjtGeom.mjGEOM_BOX)] = "box"
    out = []
    for g in range(model.ngeom):
        body = model.body(int(model.geom_bodyid[g])).name
        kind = kinds.get(int(model.geom_type[g]))
        if body not in bodies or kind is None:
            continue
        size = model.geom_size[g][: 3 if kind == "box" else 2]
        w, x, y, z = model.geom_quat[g]  # MuJoCo's (w, x, y, z)
        out.append(
            Geom(
                body,
                kind,
                tuple(float(v) for v in size),
                (float(model.geom_pos[g][0]), float(model.geom_pos[g][1]), float(model.geom_pos[g][2])),
                (float(x), float(y), float(z), float(w)),
                (float(model.geom_rgba[g][0]), float(model.geom_rgba[g][1]), float(model.geom_rgba[g][2]), 1.0),
            )
        )
    return tuple(out)
