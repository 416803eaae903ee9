"""Loads a dataset directory with LeRobot itself and prints what it read, as one JSON object on stdout.

Run with a Python that has LeRobot (0.7.1 checked; it does not install beside demotape, see
tools/make_lerobot_fixture.py for the venv):

    /tmp/lerobot-venv/bin/python tools/lerobot_check.py DIR

`LeRobotDataset("demotape/check", root=DIR)` with its default tolerance (1e-4 s), then every frame read
(`ds[i]`, which decodes its camera frame): the counts, fps, each episode's length and task, every action,
each camera frame's shape and mean, and the range of each frame's pixels. tests/dataset/test_lerobot_real.py
runs it (opt-in: `-m lerobot`).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root", type=Path)
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a local directory: nothing to fetch
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset("demotape/check", root=args.root)
    camera = next(iter(ds.meta.camera_keys))
    actions, means, shapes, lows, highs, episodes, frame_index = [], [], [], [], [], [], []
    for i in range(len(ds)):
        item = ds[i]
        image = item[camera]
        actions.append([float(v) for v in item["action"]])
        means.append(float(image.float().mean()))
        shapes.append(list(image.shape))
        lows.append(float(image.min()))
        highs.append(float(image.max()))
        episodes.append(int(item["episode_index"]))
        frame_index.append(int(item["frame_index"]))
    tasks = [str(ds.meta.episodes[e]["tasks"][0]) for e in range(ds.meta.total_episodes)]
    print(
        json.dumps(
            {
                "lerobot": __import__("lerobot").__version__,
                "episodes": ds.num_episodes,
                "frames": ds.num_frames,
                "fps": ds.fps,
                "camera": camera,
                "lengths": [int(ds.meta.episodes[e]["length"]) for e in range(ds.meta.total_episodes)],
                "tasks": tasks,
                "episode_index": episodes,
                "frame_index": frame_index,
                "actions": actions,
                "image_shapes": sorted({tuple(s) for s in shapes}),
                "image_means": means,
                "pixel_range": [min(lows), max(highs)],
                "features": sorted(ds.meta.features),
                "stats_keys": sorted(ds.meta.stats) if ds.meta.stats else [],
            }
        )
    )


if __name__ == "__main__":
    main()
