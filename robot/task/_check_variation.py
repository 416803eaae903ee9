"""Reading and validating scene variation: a task's `[variation]` table (ranges) and a concrete scene (a
deployment condition), one line per bad value naming the file, the key and what is valid (docs/tasks.md)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._reader import _MISSING, _is_number, _Reader
from .goal import GoalSpec
from .scene import (
    MAX_LIGHT_SCALE,
    TEXTURES,
    CameraFx,
    CameraRange,
    Distractor,
    DistractorRange,
    Light,
    LightRange,
    Scene,
    Surface,
    SurfaceRange,
    TargetRange,
    VariationSpec,
)
from .spec import SHAPES

MAX_DISTRACTORS = 8  # the sim preallocates this many hidden distractor bodies at most
_SIZE_COUNT = {"box": 3, "cylinder": 2, "sphere": 1}


def _choices(r: _Reader, key: str, default: Any, valid: tuple[str, ...]) -> Any:
    rule = f"must be a non-empty list of {', '.join(valid)}"
    value = r.get(key, default, rule)
    if value is None:
        return None
    if isinstance(value, list) and value and all(isinstance(v, str) and v in valid for v in value):
        return tuple(value)
    r.bad(key, value, rule)
    return None


def _rgb_ranges(r: _Reader, key: str, default: Any) -> Any:
    rule = "must be 3 [low, high] ranges (r, g, b), each in [0, 1] with low <= high"
    value = r.get(key, default, rule)
    if value is None:
        return None
    ok = isinstance(value, list) and len(value) == 3
    ok = ok and all(
        isinstance(c, list) and len(c) == 2 and all(_is_number(v) and 0 <= v <= 1 for v in c) for c in value
    )
    if ok and all(c[0] <= c[1] for c in value):
        return tuple((float(c[0]), float(c[1])) for c in value)
    r.bad(key, value, rule)
    return None


def _int_span(r: _Reader, key: str, default: Any, lo: int, hi: int) -> Any:
    rule = f"must be [low, high] integers in [{lo}, {hi}] with low <= high"
    value = r.get(key, default, rule)
    if value is None:
        return None
    ok = isinstance(value, list) and len(value) == 2 and all(type(v) is int and lo <= v <= hi for v in value)
    if ok and value[0] <= value[1]:
        return (value[0], value[1])
    r.bad(key, value, rule)
    return None


def _surface_range(r: _Reader, key: str) -> SurfaceRange | None:
    s = _Reader(r.where, r.errors, r.table[key], f"{r.prefix}{key}.", {"textures", "rgb"})
    textures = _choices(s, "textures", list(TEXTURES), TEXTURES)
    rgb = _rgb_ranges(s, "rgb", [[0.3, 0.9], [0.3, 0.9], [0.3, 0.9]])
    return None if s.absent or textures is None or rgb is None else SurfaceRange(textures, rgb)


def read_variation(raw: Any, where: str, errors: list[str]) -> VariationSpec | None:
    """The `[variation]` table (None when the spec has none); each bad value appends a line to `errors`."""
    if raw is None:
        return None
    keys = {"light", "table", "floor", "target", "distractors", "camera", "redraw_s"}
    v = _Reader(where, errors, raw, "variation.", keys)
    if v.absent:
        return None
    n0 = len(errors)
    d = LightRange()
    light = target = distractors = camera = None
    if "light" in v.table:
        r = _Reader(where, errors, v.table["light"], "variation.light.", set(LightRange.__dataclass_fields__))
        light = LightRange(
            r.span("scale", list(d.scale), 0.05, MAX_LIGHT_SCALE),
            r.number("max_tilt_deg", d.max_tilt_deg, 0.0, 60.0, " deg"),
            r.span("temperature_k", list(d.temperature_k), 2000.0, 12000.0, " K"),
        )
    table = _surface_range(v, "table") if "table" in v.table else None
    floor = _surface_range(v, "floor") if "floor" in v.table else None
    if "target" in v.table:
        r = _Reader(where, errors, v.table["target"], "variation.target.", {"rgb", "scale"})
        rgb = _rgb_ranges(r, "rgb", None) if "rgb" in r.table else None
        target = TargetRange(rgb, r.span("scale", [1.0, 1.0], 0.5, 2.0))
    if "distractors" in v.table:
        dd = DistractorRange()
        r = _Reader(where, errors, v.table["distractors"], "variation.distractors.", set(dd.__dataclass_fields__))
        distractors = DistractorRange(
            _int_span(r, "count", list(dd.count), 0, MAX_DISTRACTORS),
            _choices(r, "shapes", list(dd.shapes), SHAPES),
            r.span("size_m", list(dd.size_m), 0.005, 0.15, " m"),
            r.span("height_m", list(dd.height_m), 0.005, 0.3, " m"),
            r.span("distance_m", list(dd.distance_m), 0.02, 1.0, " m"),
            _rgb_ranges(r, "rgb", [list(c) for c in dd.rgb]),
        )
    if "camera" in v.table:
        dc = CameraRange()
        r = _Reader(where, errors, v.table["camera"], "variation.camera.", set(dc.__dataclass_fields__))
        camera = CameraRange(
            r.span("exposure", list(dc.exposure), 0.1, 4.0),
            r.span("white_balance", list(dc.white_balance), 0.5, 2.0),
            r.span("noise_sigma", list(dc.noise_sigma), 0.0, 0.3),
            r.span("blur_sigma_px", list(dc.blur_sigma_px), 0.0, 5.0, " px"),
            _int_span(r, "jpeg_quality", None, 1, 100) if "jpeg_quality" in r.table else None,
        )
    redraw = v.number("redraw_s", None, 0.01, 600.0, " s") if "redraw_s" in v.table else None
    if len(errors) > n0:
        return None
    return VariationSpec(light, table, floor, target, distractors, camera, redraw)


def check_target_scale(variation: VariationSpec, goal: GoalSpec, where: str, errors: list[str]) -> None:
    """The target's size range must keep the goal test meaningful: the goal stays where the spec puts it, so the
    scaled goal point may move at most the goal's standoff slack."""
    if variation.target is None:
        return
    lo, hi = variation.target.scale
    slack = min(goal.standoff_m - goal.min_standoff_m, goal.max_standoff_m - goal.standoff_m)
    shift = float(np.linalg.norm(goal.point)) * max(1.0 - lo, hi - 1.0)
    if shift > slack:
        errors.append(
            f"{where}: variation.target.scale = {[lo, hi]}: the scaled goal point moves up to {shift:.3f} m; it "
            f"must stay within the goal's standoff slack, {slack:.3f} m (narrow the range)"
        )


def _rgb(r: _Reader, key: str) -> Any:
    value = r.numbers(key, _MISSING, 3, 0.0, 1.0)
    return None if value is None else (value[0], value[1], value[2])


def _surface(r: _Reader, key: str) -> Surface | None:
    s = _Reader(r.where, r.errors, r.table[key], f"{r.prefix}{key}.", {"texture", "rgb"})
    texture = s.text("texture")
    if texture is not None and texture not in TEXTURES:
        s.bad("texture", texture, f"must be one of {', '.join(TEXTURES)}")
        texture = None
    rgb = _rgb(s, "rgb")
    return None if texture is None or rgb is None else Surface(texture, rgb)


def _distractor(raw: Any, prefix: str, where: str, errors: list[str]) -> Distractor | None:
    r = _Reader(where, errors, raw, prefix, {"shape", "size", "offset", "yaw_deg", "rgb"})
    n0 = len(errors)
    shape = r.text("shape")
    if shape is not None and shape not in SHAPES:
        r.bad("shape", shape, f"must be one of {', '.join(SHAPES)}")
        shape = None
    size = r.numbers("size", _MISSING, _SIZE_COUNT[shape], 0.005, 0.3, " m") if shape else None
    offset = r.numbers("offset", _MISSING, 2, -1.0, 1.0, " m")
    yaw = r.number("yaw_deg", 0.0, -180.0, 180.0, " deg")
    rgb = _rgb(r, "rgb")
    if len(errors) > n0 or shape is None or size is None:
        return None
    return Distractor(shape, size, offset, yaw, rgb)


def read_scene(raw: Any, where: str, errors: list[str], prefix: str = "") -> Scene | None:
    """A concrete scene in `Scene.to_dict()`'s layout (a condition); a table left out is the task's own."""
    keys = {"light", "table", "floor", "target", "distractors", "camera", "seed"}
    s = _Reader(where, errors, raw, prefix, keys)
    if s.absent:
        return None
    n0 = len(errors)
    d = Light()
    light = d
    if "light" in s.table:
        r = _Reader(where, errors, s.table["light"], f"{prefix}light.", set(Light.__dataclass_fields__))
        light = Light(
            r.number("scale", d.scale, 0.05, MAX_LIGHT_SCALE),
            r.number("tilt_deg", d.tilt_deg, 0.0, 60.0, " deg"),
            r.number("azimuth_deg", d.azimuth_deg, -180.0, 180.0, " deg"),
            r.number("temperature_k", d.temperature_k, 2000.0, 12000.0, " K"),
        )
    table = _surface(s, "table") if "table" in s.table else None
    floor = _surface(s, "floor") if "floor" in s.table else None
    t = _Reader(where, errors, s.table.get("target", {}), f"{prefix}target.", {"rgb", "scale"})
    target_rgb = _rgb(t, "rgb") if "rgb" in t.table else None
    target_scale = t.number("scale", 1.0, 0.5, 2.0)
    distractors = [
        _distractor(raw_d, f"{prefix}distractors[{i}].", where, errors)
        for i, raw_d in enumerate(s.tables("distractors", required=False) if s.table.get("distractors") != [] else [])
    ]
    if len(distractors) > MAX_DISTRACTORS:
        s.bad("distractors", f"{len(distractors)} entries", f"must be at most {MAX_DISTRACTORS} distractors")
    dc = CameraFx()
    c = _Reader(where, errors, s.table.get("camera", {}), f"{prefix}camera.", set(CameraFx.__dataclass_fields__))
    wb = c.numbers("white_balance", list(dc.white_balance), 3, 0.5, 2.0)
    quality = c.get("jpeg_quality", None)
    if quality is not None and not (type(quality) is int and 1 <= quality <= 100):
        c.bad("jpeg_quality", quality, "must be an integer in [1, 100]")
    camera = CameraFx(
        c.number("exposure", dc.exposure, 0.1, 4.0),
        wb,
        c.number("noise_sigma", dc.noise_sigma, 0.0, 0.3),
        c.number("blur_sigma_px", dc.blur_sigma_px, 0.0, 5.0, " px"),
        quality,
    )
    seed = s.get("seed", 0)
    if not (type(seed) is int and seed >= 0):
        s.bad("seed", seed, "must be a non-negative integer")
    if len(errors) > n0:
        return None
    kept = tuple(x for x in distractors if x is not None)
    return Scene(light, table, floor, target_rgb, target_scale, kept, camera, seed)
