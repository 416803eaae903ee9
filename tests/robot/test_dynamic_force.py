"""The force limit's property in the dynamic sim: under random policies driving a probe into the table and the
cup through the recorder's real loop (`run_session`, with `[safety.force]`), the true contact force on the tool
(MuJoCo's contacts, noise-free, every physics step) never passes the limit by more than one control tick's
worth, and every retreat's start is logged as a `force_limit` event.

One tick's worth is measured in the same test with no limit (`robot.sim.poke.one_tick_allowance_n`): the
largest rise of the contact force's per-tick peak over one tick when the probe, pressed on the table to the
limit and backing off at the retreat speed, is driven into it at the arm's top speed (35 top-speed drives), or
lands on it at the top speed."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from demotape.recorder import LoopConfig, read_session, run_session, topics
from demotape.recorder.plan import robot_sensors
from demotape.robot import SimConfig, SimRobot, load_task, load_workspace
from demotape.robot.safety import ForceLimit
from demotape.robot.sim.poke import RandomPoker, one_tick_allowance_n, start_over_table
from demotape.robot.task.rig import ToolSpec, WrenchSpec

LIMIT = ForceLimit(max_force=30.0)
SMALL = SimConfig(camera_width=32, camera_height=32)
TASK = dataclasses.replace(load_task("cup"), physics="dynamic", tool=ToolSpec("probe", length=0.2), wrench=WrenchSpec())
_ALLOWANCE: list[float] = []


def allowance() -> float:
    if not _ALLOWANCE:
        with SimRobot(SMALL, task=TASK) as sim:
            _ALLOWANCE.append(one_tick_allowance_n(sim, LIMIT))
    return _ALLOWANCE[0]


def poke(path: Path, seed: int, down: float, limit: ForceLimit | None, ticks: int = 240) -> RandomPoker:
    workspace = dataclasses.replace(load_workspace(None), force=limit)
    with SimRobot(SMALL, start_ns=0, task=TASK, seed=seed) as sim:
        start_over_table(sim, clearance_m=0.03)
        poker = RandomPoker(sim, seed, limit, down_bias=down)
        sensors, _ = robot_sensors(sim)
        run_session(sim, poker, workspace, path, (*topics.TELEOP_TOPICS, *sensors), {}, LoopConfig(ticks))
    return poker


def test_without_the_limit_the_same_policies_press_far_past_the_limit_plus_a_tick(tmp_path: Path) -> None:
    poker = poke(tmp_path / "free.mcap", seed=0, down=0.6, limit=None, ticks=360)
    assert 20.0 < allowance() < 300.0
    assert max(poker.peaks_n) > 2 * (LIMIT.max_force + allowance())  # the property below is not vacuous


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), down=st.floats(0.3, 0.9))
def test_the_contact_force_never_passes_the_limit_by_more_than_a_ticks_worth(
    tmp_path: Path, seed: int, down: float
) -> None:
    path = tmp_path / f"limit-{seed}-{down:.3f}.mcap"
    poker = poke(path, seed, down, LIMIT)
    peaks = np.array(poker.peaks_n)
    assert peaks.max() <= LIMIT.max_force + allowance(), f"{peaks.max():.1f} N"
    events = read_session(path, [topics.EVENTS]).topics[topics.EVENTS.name]
    logged = [
        int(s) for s, p in zip(events.stamps, events.payloads, strict=True) if json.loads(p)["kind"] == "force_limit"
    ]
    assert logged == poker.retreat_starts  # every retreat's first tick, and nothing else
    if peaks.max() > LIMIT.max_force:
        assert logged
