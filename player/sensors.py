"""The sensors beyond the wrist camera in a session view (docs/player.md, "Sensors"; docs/format.md, version 2).

- Every other camera is a Pinhole at its pose with its images at their own capture stamps: a world-mounted one
  fixed at its pose in the base frame (`world/cameras/NAME`), a flange-mounted one under the flange
  (`world/ee/cameras/NAME`), so Rerun composes its pose in the flange frame with the recorded flange pose. The
  pose is the session's `cameras` metadata (`position`, `optical_quat_xyzw`: x image-right, y image-down, z
  along the view); the intrinsics its first camera_info (else the metadata's size and field of view). A camera
  the metadata does not place shows its images alone (`cameras/NAME`, 2-D).
- The wrist wrench: an arrow of the force at the tool (`world/ee/wrench`, in the flange frame `tool0`, ending at
  the tool's tip where the `tool` metadata gives its length, else at the flange; FORCE_ARROW_M_PER_N) and one
  plot per axis whose path names its unit (`wrench/force_N/fx`, `wrench/torque_Nm/tx`), every sample at its
  own stamp.
- The gripper: its command and its opening as plots (`gripper/command`, `gripper/opening_m`) and, with a
  gripper `tool`, its two fingers drawn that far apart at the tool's tip (`world/ee/tool/fingers`).

Everything is logged in bulk with `send_columns` (a 125 Hz wrench is a few calls, not one per sample). The
timelines are the session view's: `times(stamps)` gives the index columns.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from demotape.robot.types import WRENCH_AXES

from .errors import PlayerError
from .rr import break_gaps
from .session import CameraData, Series, SessionData

WORLD_CAMERAS = "world/cameras"  # world-mounted cameras, fixed in the base frame
FLANGE_CAMERAS = "world/ee/cameras"  # flange-mounted cameras, moving with the flange
UNPLACED_CAMERAS = "cameras"  # cameras the metadata does not place: their images alone
WRENCH_ARROW = "world/ee/wrench"
FORCE, TORQUE = "wrench/force_N", "wrench/torque_Nm"
GRIPPER_COMMAND, GRIPPER_OPENING = "gripper/command", "gripper/opening_m"
TOOL, FINGERS = "world/ee/tool", "world/ee/tool/fingers"
# The force arrow's length per newton [m/N]: 1 cm per N, so 5 N (half a kilogram held) draws 5 cm beside a
# ~12 cm tool and the UR e-Series' 50 N full scale 0.5 m.
FORCE_ARROW_M_PER_N = 0.01
UNITS = dict(zip(WRENCH_AXES, 3 * ("N",) + 3 * ("N m",), strict=True))
_AXIS_COLOURS = ((214, 39, 40), (44, 160, 44), (31, 119, 180))  # x red, y green, z blue, as the frame axes
# How far in front of another camera its image is drawn in 3-D [m]: a flange camera's close, off the tool.
_IMAGE_PLANE_M = {"world": 0.15, "flange": 0.06}
_FINGER_M = (0.008, 0.02, 0.04)  # a drawn finger's size: thickness, width, length [m]
_TOOL_RGB, _FINGER_RGB = (70, 70, 78), (150, 150, 160)

Times = Callable[[npt.NDArray[np.int64]], list[Any]]


class Layout(NamedTuple):
    """What of the sensors a session view's layout shows: each other camera's (name, entity), the wrench, the
    gripper."""

    cameras: tuple[tuple[str, str], ...] = ()
    wrench: bool = False
    gripper: bool = False

    def __bool__(self) -> bool:
        return bool(self.cameras) or self.wrench or self.gripper


def wrench_path(axis: str) -> str:
    """The plot entity of one wrench component: `wrench/force_N/fx` ... `wrench/torque_Nm/tz`."""
    return f"{FORCE if UNITS[axis] == 'N' else TORQUE}/{axis}"


def camera_path(name: str, spec: Mapping[str, Any] | None) -> str:
    """The entity of a camera (its Pinhole; its images at PATH/image), by its metadata's `mount`."""
    mount = None if spec is None else spec.get("mount")
    root = {"world": WORLD_CAMERAS, "flange": FLANGE_CAMERAS}.get(str(mount), UNPLACED_CAMERAS)
    return f"{root}/{name}"


def layout(session: SessionData) -> Layout:
    """The sensors of a session as its layout shows them."""
    cameras = tuple((n, camera_path(n, c.spec)) for n, c in sorted(session.cameras.items()))
    gripper = session.gripper_command is not None or session.gripper_opening is not None
    return Layout(cameras, session.wrench is not None, gripper)


def _numbers(value: Any, n: int, what: str) -> list[float]:
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        out = []
    if len(out) != n or not all(np.isfinite(out)):
        raise PlayerError(f"the session's `cameras` metadata: {what} must be {n} finite numbers, got {value!r}")
    return out


def _intrinsics(camera: CameraData) -> tuple[float, ...]:
    """(width, height, fx, fy, cx, cy) [px]: the first camera_info, else from the metadata's size and fovy."""
    if camera.info is not None and np.all(np.isfinite(camera.info.values[0])):
        return tuple(float(v) for v in camera.info.values[0])
    spec = camera.spec or {}
    w, h, fovy = _numbers([spec.get("width"), spec.get("height"), spec.get("fovy_deg", 60.0)], 3, camera.name)
    f = h / 2 / float(np.tan(np.radians(fovy) / 2))
    return (w, h, f, f, w / 2, h / 2)


def log_camera_static(rr: Any, rec: Any, camera: CameraData) -> None:
    """A placed camera's pose in its mount's frame and its Pinhole (RDF: its optical frame)."""
    spec, path = camera.spec, camera_path(camera.name, camera.spec)
    if spec is None or path.startswith(UNPLACED_CAMERAS):
        return
    position = _numbers(spec.get("position"), 3, f"camera {camera.name}'s position")
    quat = _numbers(spec.get("optical_quat_xyzw"), 4, f"camera {camera.name}'s optical_quat_xyzw")
    w, h, fx, fy, cx, cy = _intrinsics(camera)
    rec.log(path, rr.Transform3D(translation=position, quaternion=quat), static=True)
    rec.log(
        path,
        rr.Pinhole(
            image_from_camera=[[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
            resolution=[w, h],
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=_IMAGE_PLANE_M[str(spec.get("mount"))],
        ),
        static=True,
    )


def log_cameras(rr: Any, rec: Any, cameras: Mapping[str, CameraData], times: Times) -> None:
    """Each other camera: its pose and Pinhole (static) and its frames at their own stamps."""
    for camera in cameras.values():
        log_camera_static(rr, rec, camera)
        if camera.images:
            rr.send_columns(
                f"{camera_path(camera.name, camera.spec)}/image",
                indexes=times(camera.stamps),
                columns=rr.EncodedImage.columns(blob=camera.images, media_type=["image/jpeg"] * len(camera.images)),
                recording=rec,
            )


def tool_tip_m(tool: Any) -> float:
    """How far along the flange's z the tool's tip is [m]: the `tool` metadata's length, 0 without a tool."""
    if not isinstance(tool, Mapping):
        return 0.0
    try:
        length = float(tool.get("length", 0.0))
    except (TypeError, ValueError):
        raise PlayerError(
            f"the session's `tool` metadata: length must be a number, got {tool.get('length')!r}"
        ) from None
    return length if np.isfinite(length) and length > 0 else 0.0


def log_sensors_static(rr: Any, rec: Any, tool: Any) -> None:
    """The plots' names, units and colours, the force arrow's place and look, and the tool (a rod along the
    flange's z, from the `tool` metadata)."""
    for k, axis in enumerate(WRENCH_AXES):
        line = rr.SeriesLines(names=[f"{axis} [{UNITS[axis]}]"], colors=[_AXIS_COLOURS[k % 3]])
        rec.log(wrench_path(axis), line, static=True)
    for path, name, colour in (
        (GRIPPER_COMMAND, "command [0 open, 1 closed]", (148, 103, 189)),
        (GRIPPER_OPENING, "opening [m]", (140, 86, 75)),
    ):
        rec.log(path, rr.SeriesLines(names=[name], colors=[colour]), static=True)
    tip = tool_tip_m(tool)
    arrow = rr.Arrows3D.from_fields(colors=[(255, 200, 0)], radii=[0.005])
    rec.log(WRENCH_ARROW, arrow, static=True)
    if tip > 0:
        radius = float(tool.get("radius", 0.008)) if isinstance(tool.get("radius"), (int, float)) else 0.008
        rod = rr.Cylinders3D(
            lengths=[tip], radii=[radius], centers=[[0.0, 0.0, tip / 2]], colors=[_TOOL_RGB], fill_mode="solid"
        )
        rec.log(TOOL, rod, static=True)


def log_wrench(rr: Any, rec: Any, wrench: Series, times: Times, tip_m: float = 0.0) -> None:
    """The wrench samples: one plot per axis (a NaN row across each gap) and the force arrow, at each sample's
    stamp: drawn as the push the world gives the tool, ending at the tool's tip (`tip_m` along the flange's z),
    so a tool pressed down reads as an arrow coming up at its tip from outside it."""
    stamps, values = break_gaps(wrench.stamps, wrench.values)
    index = times(stamps)
    for k, axis in enumerate(WRENCH_AXES):
        columns = rr.Scalars.columns(scalars=values[:, k])
        rr.send_columns(wrench_path(axis), indexes=index, columns=columns, recording=rec)
    vectors = wrench.values[:, :3] * FORCE_ARROW_M_PER_N
    columns = rr.Arrows3D.columns(vectors=vectors, origins=np.array([0.0, 0.0, tip_m]) - vectors)
    rr.send_columns(WRENCH_ARROW, indexes=times(wrench.stamps), columns=columns, recording=rec)


def log_gripper(rr: Any, rec: Any, session: SessionData, times: Times) -> None:
    """The gripper's command and opening as plots and, with a gripper tool, its fingers that far apart."""
    for path, series in ((GRIPPER_COMMAND, session.gripper_command), (GRIPPER_OPENING, session.gripper_opening)):
        if series is not None:
            stamps, values = break_gaps(series.stamps, series.values)
            columns = rr.Scalars.columns(scalars=values[:, 0])
            rr.send_columns(path, indexes=times(stamps), columns=columns, recording=rec)
    tool, opening = session.metadata.get("tool"), session.gripper_opening
    if opening is None or not isinstance(tool, Mapping) or tool.get("kind") != "gripper":
        return
    thick, width, length = _FINGER_M
    tip = tool_tip_m(tool)
    half = opening.values[:, 0] / 2 + thick / 2  # each finger's centre, either side of the flange's z
    z = np.full(len(half), tip - length / 2)
    centers = np.stack([np.stack([-half, 0 * half, z], axis=1), np.stack([half, 0 * half, z], axis=1)], axis=1)
    look = rr.Boxes3D.from_fields(
        half_sizes=[[thick / 2, width / 2, length / 2]] * 2, colors=[_FINGER_RGB], fill_mode="solid"
    )
    rec.log(FINGERS, look, static=True)
    columns = rr.Boxes3D.columns(centers=centers.reshape(-1, 3)).partition([2] * len(half))
    rr.send_columns(FINGERS, indexes=times(opening.stamps), columns=columns, recording=rec)


def log_sensors(rr: Any, rec: Any, session: SessionData, times: Times) -> None:
    """Every sensor beyond the wrist camera a session has (nothing for a session without them)."""
    if not layout(session):
        return
    log_sensors_static(rr, rec, session.metadata.get("tool"))
    log_cameras(rr, rec, session.cameras, times)
    if session.wrench is not None:
        log_wrench(rr, rec, session.wrench, times, tool_tip_m(session.metadata.get("tool")))
    log_gripper(rr, rec, session, times)


def panels(sensors: Layout) -> tuple[list[Any], list[Any], list[Any]]:
    """The layout's sensor views: (each other camera's 2-D view, the wrench plots as a force column and a
    torque column, the gripper's two plots)."""
    import rerun.blueprint as rrb

    def plot(name: str, origin: str) -> Any:
        return rrb.TimeSeriesView(name=name, origin=origin, plot_legend=rrb.PlotLegend(visible=False))

    cameras = [rrb.Spatial2DView(name=f"{name} camera", origin=path) for name, path in sensors.cameras]
    wrench = []
    if sensors.wrench:
        for axes in (WRENCH_AXES[:3], WRENCH_AXES[3:]):
            wrench.append(rrb.Vertical(*[plot(f"{a} [{UNITS[a]}]", wrench_path(a)) for a in axes]))
    gripper = []
    if sensors.gripper:
        gripper = [plot("gripper command [1]", GRIPPER_COMMAND), plot("gripper opening [m]", GRIPPER_OPENING)]
    return cameras, wrench, gripper
