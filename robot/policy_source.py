"""A learned policy as the control loop's command source, beside the teacher, device and takeover sources.

The policy comes in through `PolicyFn`: anything that maps one camera image to a twist, or to a twist and a
gripper command. The trainer's `Policy` is one; robot/ never imports it (nor torch), so the world side stays
free of the learning side.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .command import Command
from .types import FloatArray, Observation, Twist


class PolicyFn(Protocol):
    """Image (H x W x 3 uint8 RGB, the camera's) -> twist (6 floats: vx, vy, vz [m/s], wx, wy, wz [rad/s],
    end-effector frame), or 7 floats: the twist, then the gripper command (0 open .. 1 closed) of a policy trained
    on a task with a gripper. A policy with a true `needs_down` attribute is called as `policy(image, down)`,
    `down` being which way is down in the end-effector frame (`Pose.down` of the arm's flange pose)."""

    def __call__(self, image: np.ndarray) -> FloatArray: ...


class PolicySource:
    """A policy as the loop's command source: image -> twist (and, from a 7-float output, the gripper command,
    clipped to [0, 1]); a non-finite output becomes a zero twist that leaves the gripper as it is (counted).

    A deploy loop shows it each frame as the session records it (`recorder.LoopConfig.frames_as_recorded`),
    which is how the trainer saw its demos.

    Attributes:
        policy: the image-to-twist function.
        nonfinite: how many ticks the policy gave a non-finite output (commanded as zero twist instead).
    """

    def __init__(self, policy: PolicyFn) -> None:
        self.policy = policy
        self.nonfinite = 0

    def act(self, obs: Observation) -> Command:
        if getattr(self.policy, "needs_down", False):
            out = self.policy(obs.image, obs.ee_pose.down)  # type: ignore[call-arg]
        else:
            out = self.policy(obs.image)
        if not np.all(np.isfinite(out)):
            self.nonfinite += 1
            return Command(policy=Twist())
        if len(out) == 7:
            return Command(policy=Twist.from_array(out[:6]), gripper=min(1.0, max(0.0, float(out[6]))))
        return Command(policy=Twist.from_array(out))
