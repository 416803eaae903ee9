"""A learned policy as the control loop's command source, beside the teacher, device and takeover sources.

The policy comes in one of two shapes. `PolicyFn` maps one camera image to a twist, or to a twist and a gripper
command (the trainer's regressor `Policy` is one). `ObservationPolicy` reads the whole `Observation` (every
camera, the pose, the gripper, the wrench) and may keep state between ticks (a chunk policy's adapter keeps the
chunks it was given and the wrench history), so it is told when a trial starts. robot/ never imports the
trainer (nor torch), so the world side stays free of the learning side.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .command import Command
from .types import FloatArray, Observation, Twist


class PolicyFn(Protocol):
    """Image (H x W x 3 uint8 RGB, the camera's) -> twist (6 floats: vx, vy, vz [m/s], wx, wy, wz [rad/s],
    end-effector frame), or 7 floats: the twist, then the gripper command (0 open .. 1 closed) of a policy trained
    on a task with a gripper. A policy with a true `needs_down` attribute is called as `policy(image, down)`,
    `down` being which way is down in the end-effector frame (`Pose.down` of the arm's flange pose)."""

    def __call__(self, image: np.ndarray) -> FloatArray: ...


@runtime_checkable
class ObservationPolicy(Protocol):
    """A policy that reads each tick's whole `Observation`: `observe(obs)` -> 6 or 7 floats, as `PolicyFn`'s
    output (the twist [m/s, rad/s], end-effector frame, then the gripper command where it has one). It is asked
    once per tick the loop acts on (not on a stale tick), in order; `reset()` forgets what earlier ticks told
    it, for a new trial."""

    def observe(self, obs: Observation) -> FloatArray: ...

    def reset(self) -> None: ...


class PolicySource:
    """A policy as the loop's command source: its output -> twist (and, from a 7-float output, the gripper
    command, clipped to [0, 1]); a non-finite output becomes a zero twist that leaves the gripper as it is
    (counted). An `ObservationPolicy` is reset here: a source is one trial's.

    A deploy loop shows it each frame as the session records it (`recorder.LoopConfig.frames_as_recorded`, every
    camera's), which is how the trainer saw its demos.

    Attributes:
        policy: the image-to-twist function, or the policy of the whole observation.
        nonfinite: how many ticks the policy gave a non-finite output (commanded as zero twist instead).
    """

    def __init__(self, policy: PolicyFn | ObservationPolicy) -> None:
        self.policy = policy
        self.nonfinite = 0
        if isinstance(policy, ObservationPolicy):
            policy.reset()

    def _output(self, obs: Observation) -> FloatArray:
        policy = self.policy
        if isinstance(policy, ObservationPolicy):
            return policy.observe(obs)
        if getattr(policy, "needs_down", False):
            return policy(obs.image, obs.ee_pose.down)  # type: ignore[call-arg]
        return policy(obs.image)

    def act(self, obs: Observation) -> Command:
        out = self._output(obs)
        if not np.all(np.isfinite(out)):
            self.nonfinite += 1
            return Command(policy=Twist())
        if len(out) == 7:
            return Command(policy=Twist.from_array(out[:6]), gripper=min(1.0, max(0.0, float(out[6]))))
        return Command(policy=Twist.from_array(out))
