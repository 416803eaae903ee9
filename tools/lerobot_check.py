"""Loads a dataset directory with LeRobot itself and prints what it read, as one JSON object on stdout.

Run with a Python that has LeRobot (0.7.1 checked; it does not install beside demotape, see
tools/make_lerobot_fixture.py for the venv):

    /tmp/lerobot-venv/bin/python tools/lerobot_check.py DIR

`LeRobotDataset("demotape/check", root=DIR)` with its default tolerance (1e-4 s), then every frame read
(`ds[i]`, which decodes the frame of every camera): the counts, fps, each episode's length and task, every
action and state with the names LeRobot lists for them, and per camera (`cameras`) how many frames decoded,
their shapes, each frame's mean and its 8 x 8 pixel block means (`thumbs`), and the range of the pixels
(`camera`, `image_*` and `pixel_range`: the first camera's, as before). tests/dataset/test_lerobot_real.py
runs it (opt-in: `-m lerobot`).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

BLOCK = 8  # the side of the pixel blocks `thumbs` averages [px]


def _vector_names(ds: object, key: str) -> list[str] | None:
    feature = ds.meta.features.get(key)  # type: ignore[attr-defined]
    return list(feature["names"]) if feature and feature.get("names") else None


def _thumb(image: object) -> list:
    """The frame (C x H x W in [0, 1]) averaged over BLOCK x BLOCK pixel blocks, RGB, as nested lists."""
    import torch

    c, h, w = image.shape  # type: ignore[attr-defined]
    pooled = torch.nn.functional.adaptive_avg_pool2d(image.float(), (h // BLOCK, w // BLOCK))  # type: ignore[attr-defined]
    return [[round(float(v), 5) for v in row] for row in pooled.reshape(c, -1)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root", type=Path)
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a local directory: nothing to fetch
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset("demotape/check", root=args.root)
    cameras = list(ds.meta.camera_keys)
    camera = cameras[0]
    actions, states, episodes, frame_index = [], [], [], []
    keys = ("means", "shapes", "lows", "highs", "thumbs")
    per_camera: dict[str, dict[str, list]] = {k: {v: [] for v in keys} for k in cameras}
    for i in range(len(ds)):
        item = ds[i]  # decodes every camera's frame at the item's timestamp
        for key in cameras:
            image = item[key]
            per_camera[key]["means"].append(float(image.float().mean()))
            per_camera[key]["shapes"].append(tuple(image.shape))
            per_camera[key]["lows"].append(float(image.min()))
            per_camera[key]["highs"].append(float(image.max()))
            per_camera[key]["thumbs"].append(_thumb(image))
        actions.append([float(v) for v in item["action"]])
        if "observation.state" in item:
            states.append([float(v) for v in item["observation.state"]])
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
                "cameras": {
                    key: {
                        "decoded": len(c["means"]),
                        "shapes": sorted(set(c["shapes"])),
                        "means": c["means"],
                        "pixel_range": [min(c["lows"]), max(c["highs"])],
                        "thumbs": c["thumbs"],
                    }
                    for key, c in per_camera.items()
                },
                "lengths": [int(ds.meta.episodes[e]["length"]) for e in range(ds.meta.total_episodes)],
                "tasks": tasks,
                "episode_index": episodes,
                "frame_index": frame_index,
                "actions": actions,
                "action_names": _vector_names(ds, "action"),
                "states": states,
                "state_names": _vector_names(ds, "observation.state"),
                "image_shapes": sorted(set(per_camera[camera]["shapes"])),
                "image_means": per_camera[camera]["means"],
                "pixel_range": [min(per_camera[camera]["lows"]), max(per_camera[camera]["highs"])],
                "features": sorted(ds.meta.features),
                "stats_keys": sorted(ds.meta.stats) if ds.meta.stats else [],
            }
        )
    )


if __name__ == "__main__":
    main()
