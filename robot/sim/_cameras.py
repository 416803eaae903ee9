"""The sim's cameras beyond the wrist camera (a task's `[[camera]]`): their MJCF and their renders, each at its
own rate on the session clock."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import RobotError
from ..task.rig import CameraSpec
from ..types import CameraFrame


def mjcf_name(camera: CameraSpec) -> str:
    """The MJCF camera's name of a task camera."""
    return f"camera_{camera.name}"


def _mj_quat(camera: CameraSpec) -> tuple[float, float, float, float]:
    """The MJCF (w, x, y, z) quaternion of the camera: its optical frame (x right, y down, z forward) turned by
    pi about x, as MuJoCo cameras look along their -z with +y up."""
    x, y, z, w = camera.optical_quat_xyzw()
    # the Hamilton product q_optical * (w=0, x=1, y=0, z=0), in (w, x, y, z)
    return (-x, w, z, -y)


def camera_mjcf(camera: CameraSpec) -> str:
    """One camera's MJCF element (in the flange body or the worldbody, by its mount)."""
    pos = " ".join(repr(float(v)) for v in camera.position)
    quat = " ".join(f"{v:.9f}" for v in _mj_quat(camera))
    return f'<camera name="{mjcf_name(camera)}" pos="{pos}" quat="{quat}" fovy="{camera.fovy_deg:.3f}"/>'


def cameras_mjcf(cameras: Sequence[CameraSpec], mount: str) -> str:
    """The MJCF elements of the cameras on one mount ("flange" or "world")."""
    return "".join(camera_mjcf(c) for c in cameras if c.mount == mount)


class SimCameras:
    """Renders the task's other cameras, each when it is due: the first tick at or after its last frame's time
    plus one period, so a 15 Hz camera on a 30 Hz loop takes every other tick's frame.

    Args:
        model: the compiled world (its cameras named by `mjcf_name`).
        cameras: the task's cameras.
        renderer: makes an offscreen renderer of a size (height, width) [px].
    """

    def __init__(self, model: Any, cameras: Sequence[CameraSpec], renderer: Any) -> None:
        self.specs = tuple(cameras)
        self._ids = {c.name: int(model.camera(mjcf_name(c)).id) for c in self.specs}
        self._make_renderer = renderer
        self._renderers: dict[tuple[int, int], Any] = {}
        self._frames: dict[str, CameraFrame] = {}

    def frames(self, data: Any, now_ns: int) -> dict[str, CameraFrame]:
        """Each camera's newest frame at `now_ns` [ns], rendering those that are due."""
        for c in self.specs:
            last = self._frames.get(c.name)
            period_ns = 1e9 / c.rate_hz
            # A small tolerance: tick stamps are rounded to the ns, a period need not be.
            if last is None or now_ns - last.stamp_ns >= period_ns - 1e3:
                self._frames[c.name] = CameraFrame(now_ns, self._render(data, c))
        return dict(self._frames)

    def render(self, data: Any, name: str) -> np.ndarray:
        """One camera's view now, HxWx3 uint8 RGB (not scheduled: a view's own picture)."""
        spec = next((c for c in self.specs if c.name == name), None)
        if spec is None:
            raise RobotError(f"no camera {name!r}; the task has: {', '.join(c.name for c in self.specs) or 'none'}")
        return self._render(data, spec)

    def _render(self, data: Any, camera: CameraSpec) -> np.ndarray:
        size = (camera.height, camera.width)
        renderer = self._renderers.get(size)
        if renderer is None:
            renderer = self._renderers[size] = self._make_renderer(*size)
        renderer.update_scene(data, camera=self._ids[camera.name])
        return np.asarray(renderer.render())

    def close(self) -> None:
        """Frees the renderers."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()


def offscreen_size(width: int, height: int, cameras: Sequence[CameraSpec]) -> tuple[int, int]:
    """The offscreen buffer [px] every camera's render fits in (the wrist camera's size and each other's)."""
    return max([width, *(c.width for c in cameras)]), max([height, *(c.height for c in cameras)])


def camera_rate_ok(camera: CameraSpec, control_hz: float) -> bool:
    """Whether a camera's rate can be met by a loop at `control_hz`: at most one frame a tick."""
    return 0 < camera.rate_hz <= control_hz + 1e-9 and math.isfinite(camera.rate_hz)
