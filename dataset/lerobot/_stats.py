"""LeRobot's feature statistics: meta/stats.json and the `stats/<feature>/<stat>` columns of meta/episodes/.

Each feature gets min, max, mean, std, count and the quantiles q01 ... q99 (LeRobot 0.7's set). Numbers are
computed over every frame; a camera's over a sample of its frames (LeRobot samples too), as per-channel
values of RGB in [0, 1], each shaped (3, 1, 1).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ._spec import QUANTILES

F64 = npt.NDArray[np.float64]
SAMPLE_SIDE = 32  # sampled frames are strided down to about this many pixels a side


def vector_stats(values: F64) -> dict[str, Any]:
    """Stats of (N, D) values per component, as lists (count: [N])."""
    values = np.asarray(values, np.float64).reshape(len(values), -1)
    out: dict[str, Any] = {
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
        "mean": values.mean(axis=0).tolist(),
        "std": values.std(axis=0).tolist(),
        "count": [len(values)],
    }
    for name, q in QUANTILES.items():
        out[name] = np.quantile(values, q, axis=0).tolist()
    return out


def image_sample(rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """A frame strided down to about SAMPLE_SIDE pixels a side, flattened to (pixels, 3)."""
    step = max(1, max(rgb.shape[:2]) // SAMPLE_SIDE)
    return np.ascontiguousarray(rgb[::step, ::step].reshape(-1, 3))


def image_stats(samples: list[npt.NDArray[np.uint8]]) -> dict[str, Any]:
    """Per-channel stats of sampled frames (each from `image_sample`), in [0, 1], shaped (3, 1, 1)."""
    pixels = np.concatenate(samples).astype(np.float64) / 255.0
    flat = vector_stats(pixels)
    out: dict[str, Any] = {k: [[[v]] for v in flat[k]] for k in flat if k != "count"}
    out["count"] = [len(samples)]
    return out


def sample_positions(n: int) -> npt.NDArray[np.int64]:
    """Which of an episode's n frames are sampled for image stats: about n^0.75, at least 8 (or all)."""
    k = min(n, max(8, round(n**0.75)))
    return np.unique(np.linspace(0, n - 1, k).round().astype(np.int64)) if n else np.zeros(0, np.int64)


def episode_columns(per_episode: list[dict[str, dict[str, Any]]]) -> dict[str, list[Any]]:
    """`stats/<feature>/<stat>` columns (one value per episode) from each episode's stats."""
    columns: dict[str, list[Any]] = {}
    for stats in per_episode:
        for key, values in stats.items():
            for stat, value in values.items():
                columns.setdefault(f"stats/{key}/{stat}", []).append(value)
    return columns
