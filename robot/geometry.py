"""Small rotation helpers (private to robot/): matrices, quaternions, axis-angle."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .types import FloatArray


def quat_xyzw_from_matrix(rot: FloatArray) -> FloatArray:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix, with w >= 0."""
    m = rot
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def matrix_from_quat_xyzw(q: FloatArray) -> FloatArray:
    """3x3 rotation matrix of a quaternion (x, y, z, w); the quaternion need not be normalised."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def axis_angle(rot: FloatArray) -> FloatArray:
    """The rotation vector (axis * angle [rad]) of a 3x3 rotation matrix."""
    cos = np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    if angle < 1e-9:
        return np.zeros(3)
    vec = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    sin = np.sin(angle)
    if sin > 1e-6:
        return vec / (2.0 * sin) * angle
    # Near pi the antisymmetric part vanishes; take the axis from the symmetric part.
    axis = np.sqrt(np.maximum((np.diag(rot) + 1.0) / 2.0, 0.0))
    k = int(np.argmax(axis))
    axis[np.arange(3) != k] *= np.sign(rot[k, np.arange(3) != k] + rot[np.arange(3) != k, k])
    return axis / np.linalg.norm(axis) * angle


def rotation_between(a: FloatArray, b: FloatArray) -> FloatArray:
    """The rotation vector of the shortest rotation taking unit vector a onto unit vector b."""
    cross = np.cross(a, b)
    sin = float(np.linalg.norm(cross))
    cos = float(np.dot(a, b))
    angle = float(np.arctan2(sin, cos))
    if sin < 1e-9:
        if cos > 0:
            return np.zeros(3)
        # Opposite vectors: any axis perpendicular to a.
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return perp / np.linalg.norm(perp) * np.pi
    return cross / sin * angle


def rotvec_to_matrix(vec: FloatArray) -> FloatArray:
    """Rodrigues: 3x3 rotation matrix of a rotation vector (axis * angle [rad])."""
    angle = float(np.linalg.norm(vec))
    if angle < 1e-12:
        return np.eye(3)
    k = np.asarray(vec) / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def draw_offset(rng: np.random.Generator, span: tuple[float, float], by_area: bool) -> float:
    """A start's distance from the axis [m] in `span`: evenly over the distance, or `by_area` evenly over the
    ring's area (the square root of an even draw of the squared distance)."""
    lo, hi = span
    return math.sqrt(rng.uniform(lo * lo, hi * hi)) if by_area else float(rng.uniform(lo, hi))


def draw_start(
    rng: np.random.Generator,
    look: FloatArray,
    frame: Any,
    lateral_m: tuple[float, float],
    by_area: bool,
    standoff_m: tuple[float, float],
) -> tuple[FloatArray, float, float]:
    """A demo start position [m] around the goal point `look`, drawn in the goal's frame (its `u`, `v`, `up`):
    a distance `r` across the view (`draw_offset`), in any direction, and `h` back along it. Returns (position,
    r, h). The teacher (`_sample_start`) and the spec check (`_task_geometry`) draw starts alike through this."""
    r = draw_offset(rng, lateral_m, by_area)
    phi = float(rng.uniform(-math.pi, math.pi))
    h = float(rng.uniform(*standoff_m))
    return look + r * math.cos(phi) * frame.u + r * math.sin(phi) * frame.v + h * frame.up, r, h
