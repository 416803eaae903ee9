"""The env's observation and action, from the task alone (before any sim is built), and the checks between
them and the loop.

Observation (a `spaces.Dict`), laid out as LeRobot's gym envs lay theirs and as demotape's LeRobot export
names its features, so a policy trained on an export reads it unchanged (docs/gym.md):
- `pixels`: every camera's frame, HWC uint8 RGB, by camera name: `wrist` (the eye-in-hand camera, as the
  session records it: the JPEG a deployed policy sees) and each of the task's `[[camera]]`s;
- `agent_pos`: the flange pose (x, y, z [m], qx, qy, qz, qw; base frame), then where the task has them the
  wrist wrench (fx, fy, fz [N], tx, ty, tz [N m]; tool frame, newest sample) and the gripper's opening [m]:
  the export's `observation.state`.

Action: the twist (vx, vy, vz [m/s], wx, wy, wz [rad/s]) in the tool (flange) frame, then for a task with a
gripper its command (0 open .. 1 closed): each component within the sim's speed limits. The loop adds the
safety twist and clamps the sum as in `deploy`; an action outside the box is refused (`check_action`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from demotape.dataset.lerobot import vector_names
from demotape.robot import Observation, SimConfig, Task
from demotape.robot.task.rig import WRIST_CAMERA

from ._require import gymnasium
from .errors import InvalidActionError

PIXELS, STATE = "pixels", "agent_pos"  # the observation's keys: LeRobot's gym envs' names
_REACH_M = 2.0  # |x|, |y|, |z| of the flange [m]: the UR5e reaches 0.85 m from its base


class EnvLayout(NamedTuple):
    """What a task's env observes and takes: its cameras' names and sizes (height, width), the state's and
    the action's component names, and the action's bounds."""

    cameras: dict[str, tuple[int, int]]
    state: tuple[str, ...]
    action: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    wrench: bool
    gripper: bool


def layout(task: Task, camera_size: int) -> EnvLayout:
    """The env layout of `task` with its wrist camera at `camera_size` [px]."""
    wrench = task.dynamic and task.wrench is not None
    gripper = task.dynamic and task.tool is not None and task.tool.has_gripper
    cameras = {WRIST_CAMERA: (camera_size, camera_size), **{c.name: (c.height, c.width) for c in task.cameras}}
    state, action = vector_names(wrench, gripper)
    sim = SimConfig()
    top = [sim.max_linear_speed] * 3 + [sim.max_angular_speed] * 3
    low, high = np.array([-v for v in top] + [0.0] * gripper), np.array(top + [1.0] * gripper)
    return EnvLayout(cameras, state, action, low, high, wrench, gripper)


def observation_space(task: Task, where: EnvLayout) -> Any:
    """The observation's `spaces.Dict` (see the module's docstring)."""
    spaces = gymnasium().spaces
    pixels = spaces.Dict({name: spaces.Box(0, 255, (h, w, 3), np.uint8) for name, (h, w) in where.cameras.items()})
    low = [-_REACH_M] * 3 + [-1.0] * 4
    high = [_REACH_M] * 3 + [1.0] * 4
    if where.wrench:
        assert task.wrench is not None
        f, t = task.wrench.range_force, task.wrench.range_torque  # the sensor saturates at its range
        low, high = low + [-f] * 3 + [-t] * 3, high + [f] * 3 + [t] * 3
    if where.gripper:
        assert task.tool is not None
        low, high = [*low, 0.0], [*high, task.tool.stroke]
    state = spaces.Box(np.array(low), np.array(high), dtype=np.float64)
    return spaces.Dict({PIXELS: pixels, STATE: state})


def action_space(where: EnvLayout) -> Any:
    """The action's Box: each twist component within the sim's speed limit, the gripper within [0, 1]."""
    return gymnasium().spaces.Box(where.low, where.high, dtype=np.float64)


def observe(obs: Observation, where: EnvLayout) -> dict[str, Any]:
    """The env's observation of one tick's `obs` (as the loop's source sees it), every array new."""
    pixels = {WRIST_CAMERA: np.array(obs.image, dtype=np.uint8)}
    pixels.update({name: np.array(frame.image, dtype=np.uint8) for name, frame in obs.cameras.items()})
    state = list(obs.ee_pose)
    if where.wrench:
        wrench = obs.latest_wrench
        state += [0.0] * 6 if wrench is None else list(wrench)
    if where.gripper:
        state.append(0.0 if obs.gripper is None else obs.gripper)
    return {PIXELS: pixels, STATE: np.array(state, dtype=np.float64)}


def check_action(action: Any, where: EnvLayout, env_id: str) -> np.ndarray:
    """`action` as float64, or an error naming what is wrong with it.

    Raises:
        InvalidActionError: the wrong shape, a non-finite or non-numeric component, or one outside its bounds.
    """
    names = ", ".join(where.action)
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidActionError(f"{env_id}: the action {action!r} is not an array of numbers ({names})") from None
    if a.shape != where.low.shape:
        raise InvalidActionError(
            f"{env_id}: the action has shape {a.shape}, expected {where.low.shape}: {names} (docs/gym.md)"
        )
    for i, name in enumerate(where.action):
        if not np.isfinite(a[i]):
            raise InvalidActionError(f"{env_id}: action[{i}] ({name}) is {a[i]}: every component must be finite")
        if not where.low[i] <= a[i] <= where.high[i]:
            raise InvalidActionError(
                f"{env_id}: action[{i}] ({name}) = {a[i]:g} is outside the action space's "
                f"[{where.low[i]:g}, {where.high[i]:g}] ({_unit(name)})"
            )
    return a


def _unit(name: str) -> str:
    return "m/s" if name.startswith("v") else "rad/s" if name.startswith("w") else "0 open .. 1 closed"
