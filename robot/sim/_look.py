"""A varied scene in the MuJoCo world: the extra MJCF it needs, and a `Scene` applied to the compiled model.

A sim built for variation (`SimRobot(..., scene_slots=N)`, or a task with `[variation]`) has, beside the
task's world: a material per surface texture for the table and the floor (procedural textures, generated here
and written into the model before the renderer uploads them), N hidden mocap bodies for distractors (one geom
of each shape, shown one at a time), and a render with headroom. The task's lights sum to 1.35 on a surface
facing them, past the renderer's cap of 1, so scaling them up would change nothing: a varied render keeps the
ambient light, scales the two diffuse lights so the sum is exactly the cap (the task's own look), renders at
1/`HEADROOM` of that and multiplies the image by `HEADROOM`, so light up to `HEADROOM` times the task's shows.
A world without variation is never built or rendered this way (bit-identical sessions).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from ..jpeg import jpeg_roundtrip
from ..task.scene import MAX_LIGHT_SCALE, NEUTRAL_K, TEXTURES, Scene
from ..task.spec import Task

HEADROOM = MAX_LIGHT_SCALE
_AMBIENT = 0.45  # the task's headlight ambient (robot/sim/_mjcf.py)
_DIFFUSE = (0.5 * 0.55 / 0.9, 0.4 * 0.55 / 0.9)  # its headlight and sun, scaled so 0.45 + both = 1
_SPECULAR = 0.3  # the sun's (MuJoCo's default)
_TEX_PX = 256
_REPEAT = {
    "table": {"checker": "12 12", "wood": "2 2", "noise": "3 3"},
    "floor": {"checker": "8 8", "wood": "4 4", "noise": "6 6"},
}
_HIDDEN_Z = -5.0  # below the floor (z = -0.75 m), where a distractor not in the scene waits
_SHAPES = ("box", "cylinder", "sphere")


def assets_mjcf() -> str:
    """The textures and materials a varied world adds to `<asset>` (wood and noise are filled in later)."""
    lines = [
        '<texture name="var_checker" type="2d" builtin="checker" width="256" height="256" rgb1="1 1 1" '
        'rgb2="0.86 0.86 0.86" mark="edge" markrgb="0.62 0.62 0.62"/>',
        f'<texture name="var_wood" type="2d" builtin="flat" width="{_TEX_PX}" height="{_TEX_PX}" rgb1="1 1 1"/>',
        f'<texture name="var_noise" type="2d" builtin="flat" width="{_TEX_PX}" height="{_TEX_PX}" rgb1="1 1 1"/>',
    ]
    for surface, repeats in _REPEAT.items():
        for kind in TEXTURES:
            texture = "" if kind == "plain" else f' texture="var_{kind}" texrepeat="{repeats[kind]}"'
            lines.append(f'<material name="{surface}_{kind}"{texture} reflectance="0"/>')
    return "\n    ".join(lines)


def distractor_bodies_mjcf(slots: int) -> str:
    """`slots` hidden mocap bodies `distractorI`, each with a box, a cylinder and a sphere geom (all hidden)."""
    bodies = []
    for i in range(slots):
        geoms = "".join(
            f'<geom name="distractor{i}_{shape}" type="{shape}" size="0.02 0.02 0.02" rgba="0.5 0.5 0.5 0" '
            'contype="0" conaffinity="0"/>'
            for shape in _SHAPES
        )
        bodies.append(f'    <body name="distractor{i}" mocap="true" pos="0 0 {_HIDDEN_Z:g}">{geoms}</body>')
    return "\n".join(bodies)


def _wood(rng: np.random.Generator) -> np.ndarray:
    """A wood-like grain: bands along x, bent by smooth noise, with fine streaks; grey in [0.55, 1]."""
    y, x = np.mgrid[0:_TEX_PX, 0:_TEX_PX] / _TEX_PX
    bend = cv2.resize(rng.normal(0, 1, (8, 8)).astype(np.float32), (_TEX_PX, _TEX_PX), interpolation=cv2.INTER_CUBIC)
    rings = 0.5 + 0.5 * np.sin(2 * math.pi * (9.0 * y + 0.35 * bend + 0.05 * np.sin(2 * math.pi * 3 * x)))
    streaks = cv2.GaussianBlur(rng.normal(0, 1, (_TEX_PX, _TEX_PX)).astype(np.float32), (0, 0), sigmaX=6, sigmaY=0.6)
    grey = 0.78 + 0.16 * rings**3 - 0.05 + 0.06 * streaks / max(float(np.abs(streaks).max()), 1e-6)
    return np.clip(grey, 0.55, 1.0)


def _noise(rng: np.random.Generator) -> np.ndarray:
    """Smooth blotches plus fine grain; grey in [0.55, 1]."""
    coarse = cv2.resize(
        rng.uniform(0, 1, (16, 16)).astype(np.float32), (_TEX_PX, _TEX_PX), interpolation=cv2.INTER_CUBIC
    )
    fine = rng.uniform(0, 1, (_TEX_PX, _TEX_PX))
    return np.clip(0.6 + 0.25 * coarse + 0.15 * fine, 0.55, 1.0)


def _fill_texture(model: Any, name: str, grey: np.ndarray) -> None:
    tex = model.texture(name).id
    adr, n = int(model.tex_adr[tex]), int(model.tex_nchannel[tex])
    rgb = np.repeat(np.rint(grey * 255).astype(np.uint8)[..., None], n, axis=2)
    model.tex_data[adr : adr + rgb.size] = rgb.reshape(-1)


def temperature_rgb(kelvin: float) -> np.ndarray:
    """A light's colour at a colour temperature [K], relative to 6500 K's (Tanner Helland's fit of the black body)."""

    def raw(k: float) -> np.ndarray:
        t = k / 100.0
        r = 255.0 if t <= 66 else 329.698727446 * (t - 60) ** -0.1332047592
        g = 99.4708025861 * math.log(t) - 161.1195681661 if t <= 66 else 288.1221695283 * (t - 60) ** -0.0755148492
        b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.5177312231 * math.log(t - 10) - 305.0447927307)
        return np.clip(np.array([r, g, b]), 0.0, 255.0)

    rel = raw(kelvin) / raw(NEUTRAL_K)
    return np.asarray(rel / max(1.0, float(rel.max())))


def _luma(rgb: np.ndarray) -> float:
    return float(0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2])


class SceneLook:
    """Applies a `Scene` to a compiled varied world and runs the camera's image pipeline on its renders."""

    def __init__(self, model: Any, data: Any, task: Task, slots: int) -> None:
        self.model, self.data = model, data
        self.scene = Scene()
        self._rng = np.random.default_rng(0)
        textures = np.random.default_rng(20261216)  # fixed: the same wood and noise in every session
        _fill_texture(model, "var_wood", _wood(textures))
        _fill_texture(model, "var_noise", _noise(textures))
        self._surface = {s: (model.geom(s).id, int(model.geom(s).matid[0])) for s in ("table", "floor")}
        self._surface_rgba = {s: model.mat_rgba[m].copy() for s, (_, m) in self._surface.items()}
        body = model.body(task.goal.target).id
        self._target = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == body]
        self._target_body = model.geom(f"{task.goal.target}_body").id
        self._orig = {k: getattr(model, k)[self._target].copy() for k in ("geom_size", "geom_pos", "geom_rgba")}
        self._orig_rbound = model.geom_rbound[self._target].copy()
        self._slots = [
            (int(model.body(f"distractor{i}").mocapid[0]), {s: model.geom(f"distractor{i}_{s}").id for s in _SHAPES})
            for i in range(slots)
        ]
        self.apply(Scene(), np.zeros(3))

    def apply(self, scene: Scene, target_xy: np.ndarray) -> None:
        """Sets the lights, surfaces, target and distractors of `scene` (the target standing at `target_xy`)."""
        m = self.model
        if len(scene.distractors) > len(self._slots):
            from ..errors import RobotError

            raise RobotError(f"the scene has {len(scene.distractors)} distractors; this sim holds {len(self._slots)}")
        self.scene = scene
        self._rng = np.random.default_rng([scene.seed, 0x5CE4E])
        colour = temperature_rgb(scene.light.temperature_k) * scene.light.scale / HEADROOM
        m.vis.headlight.ambient[:] = _AMBIENT * colour
        m.vis.headlight.diffuse[:] = _DIFFUSE[0] * colour
        m.light_diffuse[0] = _DIFFUSE[1] * colour
        m.light_specular[0] = _SPECULAR * colour
        tilt, azimuth = math.radians(scene.light.tilt_deg), math.radians(scene.light.azimuth_deg)
        m.light_dir[0] = [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), -math.cos(tilt)]
        for name, (geom, mat) in self._surface.items():
            surface = getattr(scene, name)
            if surface is None:
                m.geom_matid[geom] = mat
                m.mat_rgba[mat] = self._surface_rgba[name]
            else:
                chosen = m.material(f"{name}_{surface.texture}").id
                m.geom_matid[geom] = chosen
                m.mat_rgba[chosen] = [*surface.rgb, 1.0]
        self._apply_target(scene)
        self._apply_distractors(scene, target_xy)

    def _apply_target(self, scene: Scene) -> None:
        m, s = self.model, scene.target_scale
        m.geom_size[self._target] = self._orig["geom_size"] * s
        m.geom_pos[self._target] = self._orig["geom_pos"] * s
        m.geom_rbound[self._target] = self._orig_rbound * s
        rgba = self._orig["geom_rgba"].copy()
        if scene.target_rgb is not None:
            new = np.asarray(scene.target_rgb)
            body_rgb = self._orig["geom_rgba"][self._target.index(self._target_body), :3]
            for k, geom_rgba in enumerate(rgba):  # parts keep their shade relative to the body
                ratio = (
                    1.0 if self._target[k] == self._target_body else _luma(geom_rgba[:3]) / max(_luma(body_rgb), 1e-3)
                )
                rgba[k, :3] = np.clip(new * ratio, 0.0, 1.0)
        m.geom_rgba[self._target] = rgba

    def _apply_distractors(self, scene: Scene, target_xy: np.ndarray) -> None:
        m = self.model
        for i, (mocap, geoms) in enumerate(self._slots):
            for geom in geoms.values():
                m.geom_rgba[geom, 3] = 0.0
            if i >= len(scene.distractors):
                self.data.mocap_pos[mocap] = [0.0, 0.0, _HIDDEN_Z]
                continue
            d = scene.distractors[i]
            geom = geoms[d.shape]
            size = np.asarray(d.size, dtype=np.float64)
            if d.shape == "box":
                half, z = size / 2, size[2] / 2
            elif d.shape == "cylinder":
                half, z = np.array([size[0], size[1] / 2, 0.0]), size[1] / 2
            else:
                half, z = np.array([size[0], 0.0, 0.0]), size[0]
            m.geom_size[geom] = half
            m.geom_pos[geom] = [0.0, 0.0, z]
            m.geom_rbound[geom] = float(np.linalg.norm(half))
            m.geom_rgba[geom] = [*d.rgb, 1.0]
            self.data.mocap_pos[mocap] = [target_xy[0] + d.offset[0], target_xy[1] + d.offset[1], 0.0]
            yaw = math.radians(d.yaw_deg)
            self.data.mocap_quat[mocap] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]

    def image(self, rendered: np.ndarray) -> np.ndarray:
        """The camera's image of a render: headroom, exposure and white balance, blur, noise, JPEG (seeded)."""
        fx = self.scene.camera
        gain = HEADROOM * fx.exposure * np.asarray(fx.white_balance, dtype=np.float32)
        x: np.ndarray = rendered.astype(np.float32) * gain
        if fx.blur_sigma_px > 0:
            x = np.asarray(cv2.GaussianBlur(x, (0, 0), fx.blur_sigma_px))
        if fx.noise_sigma > 0:
            x += self._rng.normal(0.0, fx.noise_sigma * 255.0, x.shape).astype(np.float32)
        out = np.clip(np.rint(x), 0, 255).astype(np.uint8)
        if fx.jpeg_quality is not None:
            out = jpeg_roundtrip(out, fx.jpeg_quality)
        return out
