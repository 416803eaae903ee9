"""The views of a training row that are demonstrations too: what an image may become and its twist with it.

Photometric changes (`Augment`, `shift_colours`) and the colour channels in another order (`CHANNEL_ORDERS`)
leave the twist as it is; a quarter turn about the optical axis (`rotate_twist`) and a flip across the
camera's x axis (`mirror_twist`) change image and twist together. `ShardDataset` draws which view each row
shows per seed, epoch and row.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Augment:
    """Photometric augmentation strengths (0 disables each).

    Attributes:
        brightness: largest additive brightness change, fraction of full scale.
        contrast: largest relative contrast change.
        saturation: largest relative saturation change.
        noise: std of additive Gaussian pixel noise, fraction of full scale.
    """

    brightness: float = 0.15
    contrast: float = 0.15
    saturation: float = 0.15
    noise: float = 0.01


def rotate_twist(twist: npt.NDArray[Any], quarter_turns: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """The end-effector twists (N x 6) that go with images turned by `np.rot90(image, k)` (k per row).

    np.rot90 by k (counter-clockwise) is what the eye-in-hand camera sees after the flange yaws by
    k x 90 degrees about its own z axis (the optical axis), and in the yawed frame a twist's x and y
    components, linear and angular, turn the other way: each quarter turn maps (x, y) -> (y, -x); z stays.
    The scripted teacher's command turns exactly so (it ignores yaw, and x and y share one full-stick
    scale, deadzone and noise), so the pair is a demonstration the teacher could have given.
    """
    out = np.array(twist, dtype=np.float64, copy=True)
    for k in (1, 2, 3):
        rows = np.asarray(quarter_turns) % 4 == k
        for x, y in ((0, 1), (3, 4)):
            a, b = out[rows, x].copy(), out[rows, y].copy()
            out[rows, x], out[rows, y] = ((b, -a), (-a, -b), (-b, a))[k - 1]
    return out


def mirror_twist(twist: npt.NDArray[Any], flips: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """The end-effector twists (N x 6) that go with images flipped top to bottom (`image[::-1]`, rows where
    `flips` is true).

    The image's rows run along the camera's y axis, so the flip is the view in the world mirrored across the
    plane of the camera's x and optical axes (with the camera's y turned back, a proper camera again). In the
    mirrored world the linear velocity's y and the angular velocity's x and z change sign (an angular velocity
    is a pseudo-vector: it mirrors and flips). Where the target and its goal are symmetric across that plane
    (`GoalSpec.mirror`) the scripted teacher's error there mirrors exactly so (the test renders both), and so
    does its command: gains, deadzone and noise are the same for either sign.
    """
    out = np.array(twist, dtype=np.float64, copy=True)
    rows = np.asarray(flips, dtype=bool)
    out[np.ix_(rows, np.array([1, 3, 5]))] *= -1.0
    return out


# The six orders of the colour channels, RGB first (`ShardDataset.channel_shuffle`).
CHANNEL_ORDERS = tuple(list(order) for order in itertools.permutations(range(3)))


def shift_colours(rgb: npt.NDArray[np.uint8], aug: Augment, rng: np.random.Generator) -> npt.NDArray[np.uint8]:
    """`rgb` (HxWx3 uint8) with `aug`'s photometric changes drawn from `rng`: the label stays as it is."""
    x = rgb.astype(np.float32)
    if aug.saturation:
        grey = x.mean(axis=2, keepdims=True)
        x = grey + (x - grey) * (1.0 + rng.uniform(-aug.saturation, aug.saturation))
    if aug.contrast:
        x = (x - x.mean()) * (1.0 + rng.uniform(-aug.contrast, aug.contrast)) + x.mean()
    if aug.brightness:
        x += 255.0 * rng.uniform(-aug.brightness, aug.brightness)
    if aug.noise:
        x += rng.normal(0.0, 255.0 * aug.noise, x.shape).astype(np.float32)
    return np.clip(x, 0, 255).astype(np.uint8)


def turn_vectors(vectors: npt.NDArray[Any], quarter_turns: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """N x 3 flange-frame vectors as they read after the quarter turns `rotate_twist` gives the twists."""
    padded = np.concatenate([np.asarray(vectors, dtype=np.float64), np.zeros((len(vectors), 3))], axis=1)
    return rotate_twist(padded, quarter_turns)[:, :3]


def mirror_vectors(vectors: npt.NDArray[Any], flips: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """N x 3 flange-frame vectors as they read in the mirrored world `mirror_twist` gives the twists."""
    padded = np.concatenate([np.asarray(vectors, dtype=np.float64), np.zeros((len(vectors), 3))], axis=1)
    return mirror_twist(padded, flips)[:, :3]
