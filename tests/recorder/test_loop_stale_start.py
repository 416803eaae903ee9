"""A session whose very first camera frame is already too old (a real camera slow to start): the loop stops
that tick and the file stays valid, with no /policy/twist in a session that has no policy."""

from __future__ import annotations

import time
from pathlib import Path

from demotape.recorder import LoopConfig, run_session, topics
from demotape.recorder.info import inspect_mcap
from demotape.robot import Command, Observation, SimConfig, SimRobot, Twist, Workspace, load_workspace


class LateFirstFrame(SimRobot):
    """The sim, except that its first frame arrives stamped a second before the tick."""

    def observe(self) -> Observation:
        obs = super().observe()
        if self.tick == 0:
            return Observation(obs.stamp_ns - 1_000_000_000, obs.image, obs.ee_pose, obs.joints)
        return obs


class Push:
    def act(self, obs: Observation) -> Command:
        return Command(teleop=Twist(0.02, 0, 0, 0, 0, 0), recording=True)


def test_a_stale_first_tick_in_a_teleop_session(tmp_path: Path) -> None:
    ws: Workspace = load_workspace(None)
    with LateFirstFrame(SimConfig(camera_width=32, camera_height=32), start_ns=time.time_ns()) as sim:
        done = run_session(sim, Push(), ws, tmp_path / "s.mcap", topics.TELEOP_TOPICS, {}, LoopConfig(10))
    assert done.stats.stale_ticks == 1
    counts = {t: v["count"] for t, v in inspect_mcap(done.path)["topics"].items()}
    assert counts[topics.ROBOT_TWIST.name] == 10 and topics.POLICY_TWIST.name not in counts
