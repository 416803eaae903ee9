"""Each camera's picture of a staged task at a demo's start and where its last stage's goal has held, as PNGs.

    python tools/stage_pictures.py --task pick-place [--seed 0] [--size 224] [--at STAGE] [--out docs/images/tasks]

Runs the scripted teacher on the task in the real sim, in the task's own scene (no `[variation]` drawn), the
loop `demotape record` runs (its safety workspace and force limit, the gripper's command handed on), until its
first demo ends, and writes NAME-CAMERA-start.png (the first tick of the demo) and NAME-CAMERA-goal.png (the tick
every stage has held, or with `--at` the tick that stage's goal has held: press's force, not the view it
ends at) for the wrist camera and each `[[camera]]`. docs/tasks.md shows them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from demotape.robot import SimConfig, SimRobot, load_task
from demotape.robot.task.world import StageTracker
from demotape.robot.teacher import Phase, ScriptedTeacher
from demotape.robot.types import Observation


def _frames(obs: Observation) -> dict[str, np.ndarray]:
    return {"wrist": obs.image, **{name: frame.image for name, frame in obs.cameras.items()}}


def first_demo(
    task_name: str, seed: int, size: int, at: str | None = None, limit_s: float = 180.0
) -> dict[str, dict[str, np.ndarray]]:
    """{"start": {camera: RGB image}, "goal": ...} of the teacher's first demo of the task (the wrist camera at
    `size` px, the others at theirs), the goal where stage `at` has held (None: every stage); a `SystemExit`
    where it does not reach every stage within `limit_s` [s]."""
    task = load_task(task_name)
    names = [stage.name for stage in task.stages]
    if at is not None and at not in names:
        raise SystemExit(f"{task_name}: no stage {at!r}; its stages: {', '.join(names) or 'none'}")
    ws = task.workspace()
    out: dict[str, dict[str, np.ndarray]] = {}
    with SimRobot(SimConfig(camera_width=size, camera_height=size), task=task) as sim:
        teacher = ScriptedTeacher(sim, ws, task.goal, task.teacher_config(), seed=seed, vary_scene=False)
        tracker: StageTracker | None = None
        for _ in range(round(limit_s * sim.rate_hz)):
            obs = sim.observe()
            was = teacher.phase
            action = teacher.act(obs)
            if was is Phase.REPOSITION and teacher.phase is Phase.DEMO:
                out["start"] = _frames(obs)
                tracker = StageTracker(task, sim.rate_hz)
            if tracker is not None and at is not None and "goal" not in out:
                tracker.update(obs.stamp_ns, sim.world_state())
                if tracker.current > names.index(at):
                    out["goal"] = _frames(obs)
            if teacher.demos_succeeded:
                out.setdefault("goal", _frames(obs))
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
    parser.add_argument("--at", default=None, help="the stage whose goal the goal pictures show (default: the last)")
    parser.add_argument("--out", type=Path, default=Path("docs/images/tasks"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for when, frames in first_demo(args.task, args.seed, args.size, args.at).items():
        for camera, image in frames.items():
            path = args.out / f"{args.task}-{camera}-{when}.png"
            cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
            print(path, path.stat().st_size, "bytes")


if __name__ == "__main__":
    main()
