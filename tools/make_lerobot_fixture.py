"""Writes tests/data/lerobot/ with LeRobot's own writer: the datasets `slice` must read as LeRobot writes them.

Run once with LeRobot 0.7.1 (it does not install beside demotape's pins; Python 3.12 from pyenv):

    ~/.pyenv/versions/3.12.1/bin/python -m venv /tmp/lerobot-venv
    /tmp/lerobot-venv/bin/pip install 'lerobot[dataset]==0.7.1'
    /tmp/lerobot-venv/bin/python tools/make_lerobot_fixture.py [--out tests/data/lerobot]

It writes two tiny LeRobotDataset v3.0 datasets through `LeRobotDataset.create` / `add_frame` /
`save_episode` / `finalize`, the same frames in both: `video/` (the camera as an AV1 mp4, LeRobot's default)
and `images/` (`use_videos=False`: PNG frames in the Parquet). Three episodes of 12, 9 and 15 frames at
10 fps, a 48x32 camera whose picture changes every frame, a 7-D `observation.state` named as demotape's
ee pose (x, y, z, qx, qy, qz, qw), a 6-D `action` named as a twist (vx ... wz), the `intervention` flag of
LeRobot's DAgger rollouts (on in episode 2), and two task strings. The values are a fixed function of
(episode, frame), written out in `expected.json` for the tests.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "lerobot"
FPS = 10
LENGTHS = (12, 9, 15)
HEIGHT, WIDTH = 32, 48
TASKS = ("center the camera above the cup", "center the camera above the mug")
FEATURES = {
    "observation.images.wrist": {
        "dtype": "video",
        "shape": (HEIGHT, WIDTH, 3),
        "names": ["height", "width", "channels"],
    },
    "observation.state": {"dtype": "float32", "shape": (7,), "names": ["x", "y", "z", "qx", "qy", "qz", "qw"]},
    "action": {"dtype": "float32", "shape": (6,), "names": ["vx", "vy", "vz", "wx", "wy", "wz"]},
    "intervention": {"dtype": "bool", "shape": (1,), "names": None},
}


def frame(episode: int, k: int) -> dict[str, object]:
    """The values of frame k of an episode (deterministic, so the tests can recompute them)."""
    image = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    image[..., 0] = (20 * k) % 256
    image[..., 1] = 80 * episode
    image[:, (3 * k) % WIDTH, 2] = 255  # a moving line: frames differ, so a decoded frame says which it is
    t = k / FPS
    state = np.array([0.4 + 0.01 * k, -0.1 * episode, 0.3, 1.0, 0.0, 0.0, 0.0], np.float32)
    action = np.array([0.01 * k, -0.02 * episode, 0.005, 0.0, 0.1 * np.sin(t), -0.05], np.float32)
    return {
        "observation.images.wrist": image,
        "observation.state": state,
        "action": action,
        "intervention": np.array([episode == 2]),
        "task": TASKS[episode % 2],
    }


def write(root: Path, videos: bool) -> None:
    from lerobot.datasets import LeRobotDataset

    features = {k: dict(v) for k, v in FEATURES.items()}
    if not videos:
        features["observation.images.wrist"]["dtype"] = "image"
    ds = LeRobotDataset.create("demotape/fixture", fps=FPS, features=features, root=root, use_videos=videos)
    for episode, n in enumerate(LENGTHS):
        for k in range(n):
            ds.add_frame(frame(episode, k))
        ds.save_episode()
    ds.finalize()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    import lerobot

    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    for name, videos in (("video", True), ("images", False)):
        write(args.out / name, videos)
    expected = {
        "written_by": f"lerobot {lerobot.__version__}: tools/make_lerobot_fixture.py",
        "fps": FPS,
        "lengths": list(LENGTHS),
        "tasks": [TASKS[e % 2] for e in range(len(LENGTHS))],
        "actions": [[np.asarray(frame(e, k)["action"]).tolist() for k in range(n)] for e, n in enumerate(LENGTHS)],
        "states": [
            [np.asarray(frame(e, k)["observation.state"]).tolist() for k in range(n)] for e, n in enumerate(LENGTHS)
        ],
        "intervention": [e == 2 for e in range(len(LENGTHS))],
    }
    (args.out / "expected.json").write_text(json.dumps(expected, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
