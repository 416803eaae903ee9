"""Scene variation as data: the ranges a task may vary its scene in, and one concrete scene drawn from them.

A task's optional `[variation]` table (docs/tasks.md, "Scene variation") is a `VariationSpec`: ranges for the
light, the table's and floor's colour and texture, the target's colour and size, distractor objects and the
camera's image pipeline. The scripted teacher draws a `Scene` from it between demos; a deployment condition
(lab/conditions) is a `Scene` written out by hand. `Scene.to_dict()` is the layout of a session's `/scene`
message and of a condition in a condition file. No simulator is imported here.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

TEXTURES = ("checker", "wood", "plain", "noise")  # the procedural surface textures (robot/sim/_look.py)
NEUTRAL_K = 6500.0  # the colour temperature of the task's own (white) lights [K]
MAX_LIGHT_SCALE = 1.6  # the render's headroom above the task's own light (robot/sim/_look.py)

Range = tuple[float, float]
RgbRange = tuple[Range, Range, Range]


def _plain(value: Any) -> Any:
    """Tuples as lists, recursively (JSON and TOML layouts)."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


@dataclass(frozen=True)
class LightRange:
    """How the lights vary.

    Attributes:
        scale: range of the light intensity, a fraction of the task's own lights.
        max_tilt_deg: the main light's direction is drawn up to this far off vertical, any azimuth [deg].
        temperature_k: range of the lights' colour temperature [K] (6500 K: the task's white).
    """

    scale: Range = (1.0, 1.0)
    max_tilt_deg: float = 0.0
    temperature_k: Range = (NEUTRAL_K, NEUTRAL_K)


@dataclass(frozen=True)
class SurfaceRange:
    """How a surface (the table's top, the floor) varies: a texture from a set, its colour per channel.

    Attributes:
        textures: the textures drawn from (each of `TEXTURES`).
        rgb: range of each colour channel (r, g, b), each [low, high] in [0, 1].
    """

    textures: tuple[str, ...]
    rgb: RgbRange


@dataclass(frozen=True)
class TargetRange:
    """How the target object varies.

    Attributes:
        rgb: range of its body's colour per channel (None: its own colour); its parts are shaded alike.
        scale: range of its size, a factor on every geom about where it stands (the goal stays where the
            spec puts it).
    """

    rgb: RgbRange | None = None
    scale: Range = (1.0, 1.0)


@dataclass(frozen=True)
class DistractorRange:
    """Distractor objects around the target (never overlapping it, never in the goal's view of it).

    Attributes:
        count: range of how many, [low, high] integers.
        shapes: the shapes drawn from ("box", "cylinder", "sphere").
        size_m: range of their half width (a sphere's and a cylinder's radius) [m].
        height_m: range of a box's or cylinder's height [m].
        distance_m: range of their distance from the target's centre on the table [m].
        rgb: range of their colour per channel.
    """

    count: tuple[int, int] = (0, 0)
    shapes: tuple[str, ...] = ("box", "cylinder", "sphere")
    size_m: Range = (0.02, 0.05)
    height_m: Range = (0.03, 0.12)
    distance_m: Range = (0.12, 0.3)
    rgb: RgbRange = ((0.0, 1.0), (0.0, 1.0), (0.0, 1.0))


@dataclass(frozen=True)
class CameraRange:
    """How the camera's image pipeline varies (image space, after the render, seeded).

    Attributes:
        exposure: range of the exposure gain on the image.
        white_balance: range of the red and the blue channel's gain (green stays 1).
        noise_sigma: range of the sensor noise's standard deviation, a fraction of full scale.
        blur_sigma_px: range of the Gaussian blur's sigma [px] (0: sharp).
        jpeg_quality: range of the camera's JPEG quality, [low, high] integers in [1, 100] (None: no
            compression before the recorder's own).
    """

    exposure: Range = (1.0, 1.0)
    white_balance: Range = (1.0, 1.0)
    noise_sigma: Range = (0.0, 0.0)
    blur_sigma_px: Range = (0.0, 0.0)
    jpeg_quality: tuple[int, int] | None = None


@dataclass(frozen=True)
class VariationSpec:
    """A task's `[variation]` table: what its scene may vary in. A table left out does not vary.

    Attributes:
        light: the lights, or None.
        table: the table top, or None (its checker).
        floor: the floor, or None.
        target: the target object, or None.
        distractors: distractor objects, or None (none).
        camera: the camera's image pipeline, or None (a perfect camera).
        redraw_s: within a demo, the scripted teacher draws a whole new scene every `redraw_s` seconds of it
            (domain randomisation: many scenes per demo minute; the teacher's stick never depends on the
            scene), or None: one scene per demo, drawn at the reposition before it.
    """

    light: LightRange | None = None
    table: SurfaceRange | None = None
    floor: SurfaceRange | None = None
    target: TargetRange | None = None
    distractors: DistractorRange | None = None
    camera: CameraRange | None = None
    redraw_s: float | None = None

    @property
    def max_distractors(self) -> int:
        """The most distractors a drawn scene can hold."""
        return 0 if self.distractors is None else self.distractors.count[1]

    def to_dict(self) -> dict[str, Any]:
        """The `[variation]` table's layout as plain values (tables and keys left out stay out)."""
        out: dict[str, Any] = {}
        for key, value in vars(self).items():
            if isinstance(value, float):
                out[key] = value
            elif value is not None:
                out[key] = {k: _plain(v) for k, v in asdict(value).items() if v is not None}
        return out


@dataclass(frozen=True)
class Light:
    """The lights of one scene.

    Attributes:
        scale: intensity, a fraction of the task's own lights.
        tilt_deg: the main light's direction off vertical [deg].
        azimuth_deg: the direction it is tilted towards, about the vertical from the base x axis [deg].
        temperature_k: the lights' colour temperature [K].
    """

    scale: float = 1.0
    tilt_deg: float = 0.0
    azimuth_deg: float = 0.0
    temperature_k: float = NEUTRAL_K


@dataclass(frozen=True)
class Surface:
    """A surface's texture (one of `TEXTURES`) and colour (r, g, b in [0, 1])."""

    texture: str
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class Distractor:
    """A distractor object standing on the table.

    Attributes:
        shape: "box", "cylinder" or "sphere".
        size: as a scene object's: box x, y, z extents; cylinder radius, height; sphere radius [m].
        offset: where it stands relative to the target's centre, (dx, dy) [m], base frame.
        yaw_deg: its turn about the vertical [deg].
        rgb: its colour.
    """

    shape: str
    size: tuple[float, ...]
    offset: tuple[float, float]
    yaw_deg: float = 0.0
    rgb: tuple[float, float, float] = (0.5, 0.5, 0.5)

    def footprint(self) -> tuple[float, float]:
        """The vertical cylinder it fits in: radius and height [m]."""
        if self.shape == "box":
            return 0.5 * float(self.size[0] ** 2 + self.size[1] ** 2) ** 0.5, float(self.size[2])
        if self.shape == "cylinder":
            return float(self.size[0]), float(self.size[1])
        return float(self.size[0]), 2.0 * float(self.size[0])


@dataclass(frozen=True)
class CameraFx:
    """The camera's image pipeline of one scene, applied after the render in this order: exposure and white
    balance, blur, noise, JPEG.

    Attributes:
        exposure: gain on the image.
        white_balance: gain per channel (r, g, b).
        noise_sigma: sensor noise's standard deviation, a fraction of full scale.
        blur_sigma_px: Gaussian blur's sigma [px] (0: none).
        jpeg_quality: the camera's JPEG quality (None: none).
    """

    exposure: float = 1.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    noise_sigma: float = 0.0
    blur_sigma_px: float = 0.0
    jpeg_quality: int | None = None


@dataclass(frozen=True)
class Scene:
    """One concrete scene: what the camera is shown (a `/scene` message, a deployment condition).

    A field left at its default is the task's own scene: `Scene()` changes nothing but the render's headroom.

    Attributes:
        light: the lights.
        table: the table top's texture and colour (None: the task's checker).
        floor: the floor's (None: the task's grey).
        target_rgb: the target's body colour (None: its own); its parts are shaded alike.
        target_scale: the target's size factor.
        distractors: the distractor objects.
        camera: the image pipeline.
        seed: seeds the camera's noise.
    """

    light: Light = field(default_factory=Light)
    table: Surface | None = None
    floor: Surface | None = None
    target_rgb: tuple[float, float, float] | None = None
    target_scale: float = 1.0
    distractors: tuple[Distractor, ...] = ()
    camera: CameraFx = field(default_factory=CameraFx)
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The layout of a `/scene` message and of a condition (docs/format.md): every value, plain."""
        out: dict[str, Any] = {"light": asdict(self.light)}
        for key in ("table", "floor"):
            surface = getattr(self, key)
            if surface is not None:
                out[key] = {"texture": surface.texture, "rgb": list(surface.rgb)}
        out["target"] = {"scale": self.target_scale}
        if self.target_rgb is not None:
            out["target"]["rgb"] = list(self.target_rgb)
        out["distractors"] = [_plain(asdict(d)) for d in self.distractors]
        out["camera"] = {k: v for k, v in _plain(asdict(self.camera)).items() if v is not None}
        out["seed"] = self.seed
        return out
