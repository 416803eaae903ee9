"""A random policy that pokes a dynamic world's tool into the table and the objects (`RandomPoker`), with the
true contact force it caused tick by tick: what the force limit's property test and soak drive the loop with
(tests/robot/test_dynamic_force.py, benchmarks/force_soak.py)."""

from __future__ import annotations

import math

import numpy as np

from ..command import Command
from ..errors import RobotError
from ..safety import ForceLimit
from ..types import FloatArray, Observation, Twist
from .physics import Physics
from .robot import SimConfig, SimRobot


class RandomPoker:
    """A command source of random twists, each held a random number of ticks, biased down towards the table
    (and back up when the tool is far from where it started), at up to the sim's top speeds.

    It also watches what the loop does with them: `peaks_n` holds, per tick run, the largest true contact force
    on the tool [N] over that tick's physics steps (MuJoCo's contacts, noise-free), and `retreat_starts` the
    stamps [ns] of the ticks whose wrench samples start a retreat under `limit` (the loop's rule, asked
    independently: each should be logged as a `force_limit` event).

    Args:
        sim: a dynamic sim (its contact watch is switched on).
        seed: the policy's random draws.
        limit: the force limit the loop runs under (None: none).
        down_bias: the share of the linear speed drawn straight down (world -z) [0, 1].
        hold_ticks: the range of ticks a twist is held.
    """

    def __init__(
        self,
        sim: SimRobot,
        seed: int,
        limit: ForceLimit | None = None,
        down_bias: float = 0.5,
        hold_ticks: tuple[int, int] = (2, 15),
    ) -> None:
        if sim.physics is None:
            raise RobotError('RandomPoker needs a dynamic sim (physics = "dynamic")')
        self.sim, self.limit = sim, limit
        self._physics = sim.physics
        self._physics.watch_contacts = True
        self._physics.contact_peak_n = 0.0
        self._rng = np.random.default_rng(seed)
        self._down, self._hold = float(down_bias), hold_ticks
        self._home = sim.ee_position().copy()
        self._twist = Twist()
        self._left = 0
        self._retreating = False
        self.peaks_n: list[float] = []
        self.retreat_starts: list[int] = []

    def act(self, obs: Observation) -> Command:
        """The next twist; first notes the contact peak of the tick just run and whether a retreat starts."""
        if self.sim.tick > 0:
            self.peaks_n.append(self._physics.contact_peak_n)
        self._physics.contact_peak_n = 0.0
        if self.limit is not None:
            over = self.limit.retreat(obs.wrench) is not None
            if over and not self._retreating:
                self.retreat_starts.append(obs.stamp_ns)
            self._retreating = over
        if self._left <= 0:
            self._twist, self._left = self._draw(), int(self._rng.integers(self._hold[0], self._hold[1] + 1))
        self._left -= 1
        return Command(teleop=self._twist, recording=True, gripper=float(self._rng.random() < 0.5))

    def _draw(self) -> Twist:
        """A random twist in the flange frame: linear up to the sim's top speed, mostly down (up when the tool
        has strayed more than 15 cm from its start), angular up to the top angular speed."""
        cfg, rot = self.sim.config, self.sim.ee_rotation()
        lin = _ball(self._rng) * (1.0 - self._down)
        away = self.sim.ee_position() - self._home
        lin += -away / max(float(np.linalg.norm(away)), 1e-9) if np.linalg.norm(away) > 0.15 else [0, 0, -self._down]
        lin *= cfg.max_linear_speed * float(self._rng.uniform(0.3, 1.0)) / max(float(np.linalg.norm(lin)), 1e-9)
        ang = _ball(self._rng) * cfg.max_angular_speed * float(self._rng.uniform(0.0, 1.0))
        return Twist.from_array(np.concatenate([rot.T @ lin, rot.T @ ang]))


def _ball(rng: np.random.Generator) -> FloatArray:
    """A random direction times a random length in [0, 1]."""
    v = rng.normal(0.0, 1.0, 3)
    return v / max(float(np.linalg.norm(v)), 1e-12) * math.sqrt(float(rng.random()))


def start_over_table(sim: SimRobot, xy: tuple[float, float] = (0.45, 0.12), clearance_m: float = 0.005) -> None:
    """Puts the arm, flange looking straight down as at home, with the tool's tip `clearance_m` over the table at
    `xy` [m] (the flange's x, y), at rest."""
    length = 0.0 if sim.task.tool is None else sim.task.tool.length
    rot = sim.ee_rotation()
    sim.set_joints(sim.solve_ik(np.array([xy[0], xy[1], length + clearance_m]), rot))


def one_tick_allowance_n(sim: SimRobot, limit: ForceLimit, ticks: int = 6) -> float:
    """One control tick's worth of contact force [N], measured: the largest rise of the true contact force's
    per-tick peak from one tick to the next when the tool, pressed on the table to the limit, is driven into it
    at the arm's top speed every other tick, backing off at the retreat speed in between (the most often the
    loop's force limit lets a drive resume: the retreat's tick, then the drive again), with no limit; over 35
    top-speed drives (the linear top speed along the tool or 27 degrees off it, alone and with the top angular
    speed about any flange axis on top) with the flange looking straight down and tilted 29 degrees four ways,
    and 40 random top-speed drives looking down; and when the tool lands on the table from 4 cm above at the
    top speed. A tilted tool turns the angular speed into the tip's speed into the table, so tilts matter.

    The sim is left where the last press left it.
    """
    physics = sim.physics
    if physics is None:
        raise RobotError("one_tick_allowance_n needs a dynamic sim")
    cfg, physics.watch_contacts = sim.config, True
    worst = _approach_rise_n(sim, physics, ticks)
    press, back = Twist(0, 0, 0.02), Twist(0, 0, -limit.retreat_speed)
    grid = _top_twists(cfg.max_linear_speed, cfg.max_angular_speed)
    for i, start in enumerate(_tilted_starts(sim)):
        drives = grid + (_random_twists(np.random.default_rng(0), cfg, 40) if i == 0 else [])
        for lin, ang in drives:
            sim.set_joints(start)
            peaks = _peaks(sim, [press] * 300, until_n=limit.max_force)
            drive = Twist.from_array(np.concatenate([lin, ang]))
            peaks += _peaks(sim, [back, drive] * ticks)  # the drive resumed every other tick, as soon as it may
            worst = max(worst, float(np.max(np.diff(peaks))))
    return worst


def _peaks(sim: SimRobot, twists: list[Twist], until_n: float = math.inf) -> list[float]:
    """Commands `twists` one a tick; each tick's peak contact force [N] (stopping at the first over `until_n`)."""
    physics = sim.physics
    assert physics is not None
    out = []
    for twist in twists:
        physics.contact_peak_n = 0.0
        sim.command(twist)
        out.append(physics.contact_peak_n)
        if out[-1] >= until_n:
            break
    return out


def _top_twists(linear: float, angular: float) -> list[tuple[FloatArray, FloatArray]]:
    """The top-speed drives `one_tick_allowance_n` tries (flange frame): the top linear speed along the tool
    and 27 degrees off it towards the flange's +-x and +-y, each alone and with the top angular speed about the
    flange's +-x, +-y or +-z."""
    out = []
    for a, b in ((0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)):
        lin = np.array([a, b, 1.0]) / math.hypot(a, b, 1.0) * linear
        for axis in range(-1, 6):
            ang = np.zeros(3)
            if axis >= 0:
                ang[axis % 3] = angular if axis < 3 else -angular
            out.append((lin, ang))
    return out


def _tilted_starts(sim: SimRobot, tilt_rad: float = 0.5) -> list[FloatArray]:
    """Joint positions with the tool's tip 5 mm over the table, the flange looking down and tilted by
    `tilt_rad` about the base's +-x and +-y (the first straight down)."""
    from ..geometry import rotvec_to_matrix

    start_over_table(sim)
    down, tip = sim.ee_rotation(), sim.ee_position() + sim.ee_rotation() @ _tip(sim)
    out = [np.array(sim.data.qpos[:6])]
    for rotvec in ((tilt_rad, 0, 0), (-tilt_rad, 0, 0), (0, tilt_rad, 0), (0, -tilt_rad, 0)):
        rot = rotvec_to_matrix(np.array(rotvec, dtype=np.float64)) @ down
        out.append(sim.solve_ik(tip - rot @ _tip(sim), rot))
    return out


def _tip(sim: SimRobot) -> FloatArray:
    """The tool's tip in the flange frame [m] (its axis is off the flange's: robot/sim/_tool.py)."""
    from ._tool import TOOL_OFFSET_M

    length = 0.0 if sim.task.tool is None else sim.task.tool.length
    return np.array([0.0, TOOL_OFFSET_M, length])


def _random_twists(rng: np.random.Generator, cfg: SimConfig, n: int) -> list[tuple[FloatArray, FloatArray]]:
    """`n` random top-speed drives (flange frame): the top linear speed within 60 degrees of the tool's axis,
    a random angular velocity of up to the top angular speed."""
    out: list[tuple[FloatArray, FloatArray]] = []
    while len(out) < n:
        lin = rng.normal(0.0, 1.0, 3)
        lin /= np.linalg.norm(lin)
        if lin[2] < 0.5:
            continue
        out.append((lin * cfg.max_linear_speed, _ball(rng) * cfg.max_angular_speed))
    return out


def _approach_rise_n(sim: SimRobot, physics: Physics, ticks: int) -> float:
    """The largest one-tick rise of the contact force's per-tick peak [N] when the tool, 4 cm over the table,
    is driven into it at the top linear speed (already at it when it lands)."""
    start_over_table(sim, clearance_m=0.04)
    physics.contact_peak_n, before, worst = 0.0, 0.0, 0.0
    for _ in range(ticks + 6):
        sim.command(Twist(0, 0, sim.config.max_linear_speed))
        worst = max(worst, physics.contact_peak_n - before)
        before, physics.contact_peak_n = physics.contact_peak_n, 0.0
    return worst


def one_tick_rise_n(peaks_n: list[float]) -> float:
    """The largest rise of the contact force [N] from one tick's peak to the next's."""
    if len(peaks_n) < 2:
        return 0.0
    return float(np.max(np.diff(np.asarray(peaks_n))))
