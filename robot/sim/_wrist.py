"""The sim's wrist force/torque sensor (`[wrench]`): MuJoCo's force and torque sensors at the tool mount turned
into the documented reading (docs/format.md, "/wrench"), the tool's weight compensated, the sensor's errors
added."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..task.rig import WrenchSpec
from ..types import FloatArray, Wrench, WrenchSample
from ._tool import FT_SITE, TOOL_BODY

NS_PER_MINUTE = 60_000_000_000


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """a x b of two 3-vectors (np.cross costs more than the rest of a sample)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class WristSensor:
    """Reads the wrench the world exerts on the tool, in `tool0`, torque about its origin.

    MuJoCo's force and torque sensors give the wrench the flange exerts on the tool's subtree (the tool body
    and, on a gripper, its fingers), in the site's frame, the torque about the site. In statics that wrench
    balances the subtree's weight and whatever touches the tool, so the world's wrench on the tool is minus
    it, less the subtree's weight: the weight taken off as a UR's payload setting does (mass and centre of
    mass; the live centre of mass, though a gripper's symmetric fingers do not move it). A gripped object is not
    part of the tool: its weight reaches the sensor through the fingers' contacts and reads as a load.
    Accelerating the tool adds its inertial force, as on a real sensor.

    Args:
        model: the compiled dynamic world (with the `ft` site and the `ft_force`/`ft_torque` sensors).
        data: its data.
        spec: the sensor's rate, noise, bias, drift and range.
        start_ns: the session clock's start [ns] (the drift grows from it).
        seed: the noise generator's seed.
    """

    def __init__(self, model: Any, data: Any, spec: WrenchSpec, start_ns: int, seed: int) -> None:
        self.spec = spec
        self._data = data
        self._force = int(model.sensor("ft_force").adr[0])
        self._torque = int(model.sensor("ft_torque").adr[0])
        self._site = int(model.site(FT_SITE).id)
        self._body = int(model.body(TOOL_BODY).id)
        self._weight = float(model.body_subtreemass[self._body]) * np.array(model.opt.gravity, dtype=np.float64)
        self._start_ns = int(start_ns)
        self._rng = np.random.default_rng(seed)
        self._bias = np.asarray(spec.bias, dtype=np.float64)
        self._drift = np.asarray(spec.drift, dtype=np.float64)
        self._sigma = np.array([spec.noise_force] * 3 + [spec.noise_torque] * 3)
        self._range = np.array([spec.range_force] * 3 + [spec.range_torque] * 3)

    def true_wrench(self) -> FloatArray:
        """The compensated wrench (fx, fy, fz, tx, ty, tz) [N, N m] in tool0 for the data's last computed state,
        without the sensor's errors."""
        d = self._data
        rot = d.site_xmat[self._site].reshape(3, 3)
        weight = rot.T @ self._weight
        com = rot.T @ (d.subtree_com[self._body] - d.site_xpos[self._site])
        force = -d.sensordata[self._force : self._force + 3] - weight
        torque = -d.sensordata[self._torque : self._torque + 3] - _cross(com, weight)
        return np.concatenate([force, torque])

    def sample(self, stamp_ns: int) -> WrenchSample:
        """One reading stamped `stamp_ns` [ns]: the true wrench plus bias, drift (linear in the minutes since
        the session's start) and white noise, each axis saturated at the sensor's range."""
        minutes = (stamp_ns - self._start_ns) / NS_PER_MINUTE
        value = self.true_wrench() + self._bias + self._drift * minutes
        if self._sigma.any():
            value = value + self._rng.normal(0.0, 1.0, 6) * self._sigma
        value = np.clip(value, -self._range, self._range)
        return WrenchSample(int(stamp_ns), Wrench(*(float(v) for v in value)))
