"""A diagnostic: a policy's trials with its tilt commands replaced by an oracle's, to ask what a policy that
knew its tilt would do.

    python tools/tilt_oracle.py RUN_DIR/model.pt --out DIR [--conditions default] [--task cup-varied]

Deploys the policy as `demotape deploy` does (the default poses x 2 trials, in this process), except that
each tick its wx and wy, the two rotations that tilt the optical axis, are replaced by a proportional
controller that turns the optical axis onto straight down from the arm's own pose (the flange rotation every
arm reports; gains and limits as the scripted teacher's). Its linear and yaw commands stay the policy's. Only
for goals that look straight down (the cup tasks). Writes DIR/report.json and the trial sessions, as deploy
does; `python tools/failure_modes.py` reads them once DIR is laid out as a study's deploy folder.

If these trials succeed where the plain policy's end as aimed near misses (tools/failure_modes.py), what the
policy lacks is its tilt, not where the cup is: docs/results/varied/ says what it showed.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import demotape.lab._sim_trial as sim_trial
from demotape.lab import DeployConfig, deploy
from demotape.robot import TeacherConfig
from demotape.robot.command import Command
from demotape.robot.geometry import matrix_from_quat_xyzw
from demotape.robot.policy_source import PolicySource
from demotape.robot.types import Observation, Twist

DOWN = np.array([0.0, 0.0, -1.0])


def tilt_command(rotation: np.ndarray, teacher: TeacherConfig) -> np.ndarray:
    """(wx, wy, wz) in the flange frame that turn its optical axis (z) onto straight down, proportionally and
    saturating as the scripted teacher's stick does (no lag, noise or deadzone)."""
    axis = rotation[:, 2]
    cross = np.cross(axis, DOWN)
    sin = float(np.linalg.norm(cross))
    angle = math.atan2(sin, float(np.dot(axis, DOWN)))
    world = cross / sin * angle if sin > 1e-9 else np.zeros(3)
    wanted = np.clip(teacher.gain_angular * (rotation.T @ world) / teacher.max_angular, -1.0, 1.0)
    return wanted * teacher.max_angular


class TiltOracleSource(PolicySource):
    """The policy's command with its wx, wy from `tilt_command` (its vx, vy, vz and wz kept)."""

    teacher = TeacherConfig()

    def act(self, obs: Observation) -> Command:
        twist = super().act(obs).policy
        assert twist is not None
        out = twist.as_array()
        out[3:5] = tilt_command(matrix_from_quat_xyzw(obs.ee_pose.quat_xyzw), self.teacher)[:2]
        return Command(policy=Twist.from_array(out))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("policy", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--conditions", default=None, help="a condition set or one condition, as deploy takes")
    parser.add_argument("--task", default=None, help="the task (default: the policy's)")
    parser.add_argument("--seed", type=int, default=0, help="trial noise, as the study's seed")
    args = parser.parse_args()
    sim_trial.PolicySource = TiltOracleSource  # type: ignore[misc]  # the one change: in this process only
    config = DeployConfig(args.policy, args.out, task=args.task, conditions=args.conditions, seed=args.seed, workers=1)
    report = deploy(config)
    overall = report["overall"]
    print(f"{overall['successes']} of {overall['trials']} with the tilt oracle; {args.out / 'report.json'}")


if __name__ == "__main__":
    main()
