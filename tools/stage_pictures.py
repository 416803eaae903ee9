"""Each camera's picture of a staged task at a demo's start and where its last stage's goal has held, as PNGs.

    python tools/stage_pictures.py --task pick-place [--seed 0] [--size 224] [--out docs/images/tasks]

Runs the scripted teacher on the task in the real sim (the loop `demotape record` runs: its safety workspace and
force limit, the gripper's command handed on) until its first demo ends, and writes NAME-CAMERA-start.png (the
first tick of the demo) and NAME-CAMERA-goal.png (the tick every stage has held) for the wrist camera and each
`[[camera]]`. docs/tasks.md shows them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from demotape.robot import SimConfig, SimRobot, load_task
from demotape.robot.teacher import Phase, ScriptedTeacher
from demotape.robot.types import Observation


def _frames(obs: Observation) -> dict[str, np.ndarray]:
    return {"wrist": obs.image, **{name: frame.image for name, frame in obs.cameras.items()}}


def first_demo(task_name: str, seed: int, size: int, limit_s: float = 180.0) -> dict[str, dict[str, np.ndarray]]:
    """{"start": {camera: RGB image}, "goal": ...} of the teacher's first demo of the task (the wrist camera at
    `size` px, the others at theirs); a `SystemExit` where it does not reach every stage within `limit_s` [s]."""
    task = load_task(task_name)
    ws = task.workspace()
    out: dict[str, dict[str, np.ndarray]] = {}
    with SimRobot(SimConfig(camera_width=size, camera_height=size), task=task) as sim:
        teacher = ScriptedTeacher(sim, ws, task.goal, task.teacher_config(), seed=seed)
        for _ in range(round(limit_s * sim.rate_hz)):
            obs = sim.observe()
            was = teacher.phase
            action = teacher.act(obs)
            if was is Phase.REPOSITION and teacher.phase is Phase.DEMO:
                out["start"] = _frames(obs)
            if teacher.demos_succeeded:
                out["goal"] = _frames(obs)
                return out
            if teacher.demos_started and teacher.phase is Phase.REPOSITION:
                raise SystemExit(f"{task_name}: the teacher's first demo (seed {seed}) did not reach every stage")
            if action.gripper is not None:
                sim.grip(action.gripper)
            retreat = None if ws.force is None else ws.force.retreat(obs.wrench)
            safety = ws.safety_twist(obs.ee_pose)
            sim.command(safety + retreat if retreat is not None else action.twist + action.disturbance + safety)
    raise SystemExit(f"{task_name}: no demo ended within {limit_s} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--out", type=Path, default=Path("docs/images/tasks"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for when, frames in first_demo(args.task, args.seed, args.size).items():
        for camera, image in frames.items():
            path = args.out / f"{args.task}-{camera}-{when}.png"
            cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
            print(path, path.stat().st_size, "bytes")


if __name__ == "__main__":
    main()
