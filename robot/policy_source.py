"""A learned policy as the control loop's command source, beside the teacher, device and takeover sources.

The policy comes in through `PolicyFn`: anything that maps one camera image to a twist. The trainer's
`Policy` is one; robot/ never imports it (nor torch), so the world side stays free of the learning side.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .camera import jpeg_roundtrip
from .command import Command
from .errors import RobotError
from .types import FloatArray, Observation, Twist


class PolicyFn(Protocol):
    """Image (H x W x 3 uint8 RGB, the camera's) -> twist (6 floats: vx, vy, vz [m/s], wx, wy, wz [rad/s],
    end-effector frame)."""

    def __call__(self, image: np.ndarray) -> FloatArray: ...


class PolicySource:
    """A policy as the loop's command source: image -> twist; a non-finite output becomes zero (counted).

    The policy sees each frame as the session records it, which is how the trainer saw its demos: a frame
    the camera sent as JPEG is already that (its decoded bytes are what the recording holds); any other is
    encoded at `jpeg_quality`, as the recorder will encode it, and decoded. So a deploy session's recorded
    images are exactly what its policy saw, and the policy sees what it was trained on, not the raw render.

    Attributes:
        policy: the image-to-twist function.
        jpeg_quality: the recording's JPEG quality (1-100); None gives the policy the frame as rendered.
        nonfinite: how many ticks the policy gave a non-finite twist (commanded as zero instead).
    """

    def __init__(self, policy: PolicyFn, jpeg_quality: int | None = None) -> None:
        if jpeg_quality is not None and not 1 <= jpeg_quality <= 100:
            raise RobotError(f"PolicySource jpeg_quality must be in [1, 100], got {jpeg_quality}")
        self.policy = policy
        self.jpeg_quality = jpeg_quality
        self.nonfinite = 0

    def act(self, obs: Observation) -> Command:
        image = obs.image
        if obs.jpeg is None and self.jpeg_quality is not None:
            image = jpeg_roundtrip(image, self.jpeg_quality)
        out = self.policy(image)
        if not np.all(np.isfinite(out)):
            self.nonfinite += 1
            out = np.zeros(6)
        return Command(policy=Twist.from_array(out))
