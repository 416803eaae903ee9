"""The camera's view at the goal under each deployment condition, as PNGs (docs/images/conditions/).

    python tools/condition_screenshots.py [--task cup] [--size 224] [--out docs/images/conditions]

Writes SET-NAME.png for every condition of the task's built-in condition file (lab/conditions/), and none.png
(the task's own scene), each from the goal pose: what a policy sees when it has arrived. docs/lab.md shows them.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from demotape.lab.conditions import builtin_file, read_conditions
from demotape.robot import Scene, SimConfig, SimRobot, Task, load_task


def goal_view(task: Task, scene: Scene | None, size: int) -> np.ndarray:
    """The camera image (RGB) at the task's goal, the target where the spec puts it, under `scene`."""
    slots = None if scene is None else len(scene.distractors)
    with SimRobot(SimConfig(camera_width=size, camera_height=size), task=task, scene_slots=slots) as sim:
        if scene is not None:
            sim.apply_scene(scene)
        frame = task.goal.frame(sim.target_position(), sim.target_yaw())
        rotation = task.goal.rotation(frame)
        sim.set_joints(
            sim.solve_ik(
                task.goal.aim(sim.target_position(), sim.target_yaw()),
                sim.ee_rotation() if rotation is None else rotation,
            )
        )
        return sim.render()


def render_conditions(task_name: str, size: int, out: Path) -> list[Path]:
    """Every condition's goal view of a task's built-in conditions, and the task's own, as PNGs in `out`."""
    task = load_task(task_name)
    path = builtin_file(task)
    if path is None:
        raise SystemExit(f"no built-in conditions for task {task_name}")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    shots: list[tuple[str, Scene | None]] = [("none", None)]
    for set_name, conditions in read_conditions(path, task).items():
        shots += [(f"{set_name}-{c.name}", replace(c.scene, seed=0)) for c in conditions]
    for name, scene in shots:
        image = goal_view(task, scene, size)
        target = out / f"{name}.png"
        cv2.imwrite(str(target), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        written.append(target)
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cup")
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs/images/conditions")
    args = parser.parse_args()
    for path in render_conditions(args.task, args.size, args.out):
        print(path)


if __name__ == "__main__":
    main()
