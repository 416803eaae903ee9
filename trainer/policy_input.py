"""What a policy reads at one control tick: the one input every policy family's `act` takes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from demotape.robot import Observation


@dataclass(frozen=True)
class PolicyInput:
    """What a policy reads at one control tick (`Policy.act`); each policy reads the parts it was trained on
    (`ChunkPolicy.cameras`, `needs_state`, `wrench_history`; the regressor the wrist image, and the pose where it
    takes which way is down).

    Attributes:
        images: camera name -> its newest frame, HxWx3 uint8 RGB of any size (resized as in training); the
            wrist camera is "wrist" (`demotape.robot.Observation.image`), the others by their names
            (`Observation.cameras`).
        pose: the flange (`tool0`) pose in the robot base frame: x, y, z [m], then the orientation's quaternion
            x, y, z, w (`demotape.robot.Pose`'s order, ROS's and the shard's pose_q* columns'; MuJoCo's puts w
            first); it need not be unit length, and q and -q are the same input.
        gripper_opening: the gripper's measured opening [m] (`Observation.gripper`), None without a gripper.
        wrench: the wrist wrench of the latest ticks, oldest first, N x 6: fx, fy, fz [N], tx, ty, tz [N m], the
            world on the tool in `tool0`, the tool's weight taken off (the tick's latest `/wrench` sample, as a
            shard's row holds it: `Observation.latest_wrench`); None without a sensor. A policy reads its last H
            rows, the first repeated where there are fewer (a trial's first ticks, as training fills a demo's).
    """

    images: Mapping[str, npt.NDArray[np.uint8]]
    pose: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    gripper_opening: float | None = None
    wrench: Any = None


def observed_input(obs: Observation, wrench: npt.ArrayLike | None = None) -> PolicyInput:
    """One tick's `Observation` as a policy's input, the mapping the docstring of `PolicyInput` gives: the wrist
    frame as "wrist", every other camera's newest frame by its name, the flange pose (x, y, z, qx, qy, qz, qw),
    the gripper's opening.

    Args:
        obs: the tick's observation (the frames as the session records them, in a deploy loop).
        wrench: the wrench history the caller kept, N x 6 oldest first (`ChunkRunner`: each tick's
            `Observation.latest_wrench`); None without a sensor.
    """
    from demotape.robot.task.rig import WRIST_CAMERA

    images = {WRIST_CAMERA: obs.image, **{name: frame.image for name, frame in obs.cameras.items()}}
    return PolicyInput(images, tuple(float(v) for v in obs.ee_pose), obs.gripper, wrench)
