"""Sessions with other cameras and a tool on the flange, recorded like `tests/_sensors.py`'s
`record_sensor_session` (its `SensorSim`: real renders, the synthetic wrench and gripper): the player's tests and
the documentation's sensor pictures (tools/screenshots.py) use them."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import torch

from demotape.recorder.loop import LoopConfig
from demotape.recorder.plan import SessionPlan, task_workspace
from demotape.robot import ScriptedTeacher, SimConfig, TeacherSource, load_task
from demotape.robot.task.rig import CameraSpec, ToolSpec
from demotape.trainer import checkpoint
from tests._sensors import SensorSim

# A camera on the flange beside the wrist camera, looking along the tool, and a gripper on the flange.
HAND_CAMERA = CameraSpec("hand", "flange", (0.05, 0.0, 0.02), (0.0, 0.0, 0.3), width=64, height=48, rate_hz=10.0)
GRIPPER = ToolSpec("gripper", length=0.14, radius=0.01)


def record_rig_session(
    out_dir: Path,
    cameras: tuple[CameraSpec, ...],
    tool: ToolSpec | None,
    seconds: float = 3.0,
    size: int = 64,
    seed: int = 0,
) -> Path:
    """Records the scripted teacher in the cup task with these cameras and tool (its `tool` metadata) on a
    `SensorSim`; returns the session's path. With a tool the world is dynamic (the sim builds a tool only
    there); `SensorSim`'s synthetic wrench and opening stand in for the sensors either way."""
    task = replace(load_task("cup"), cameras=cameras, tool=tool, physics="kinematic" if tool is None else "dynamic")
    workspace = task_workspace(task, None)
    config = SimConfig(camera_width=size, camera_height=size)
    with SensorSim(config, start_ns=time.time_ns(), task=task) as sim:
        teacher = ScriptedTeacher(sim, workspace, task.goal, task.teacher_config(), seed=seed)
        plan = SessionPlan.new(out_dir, "teleop").for_sim(sim, workspace, seed)
        done = plan.run(sim, TeacherSource(teacher), workspace, LoopConfig(round(seconds * config.rate_hz)))
    return done.path


def with_gripper_output(policy_path: Path, out: Path) -> Path:
    """The policy with a 7th output beside its twist (a gripper command): its head's last layer widened by one
    row, the six twist rows as trained, so its twist is the 6-output policy's to the last bit."""
    data = checkpoint.load(policy_path)
    state = dict(data["state_dict"])
    weight, bias = state["head.4.weight"], state["head.4.bias"]
    state["head.4.weight"] = torch.cat([weight, torch.full((1, weight.shape[1]), 0.01)])
    state["head.4.bias"] = torch.cat([bias, torch.tensor([0.5])])
    payload = {k: v for k, v in data.items() if k not in ("format_version", "kind")}
    checkpoint.save(out, {**payload, "model": {**data["model"], "gripper": True}, "state_dict": state})
    return out
