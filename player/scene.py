"""The 3-D scene of a session: the arm, the flange with its camera (a Pinhole with the image on it), the cup
and the safety workspace. Entity paths are listed in docs/player.md.

Every part has a static half (logged once: geoms, the pinhole, wireframes) and a per-tick half (transforms,
images), logged in bulk with `send_columns` by the session view and row by row by a live logger.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np
import numpy.typing as npt

WORLD = "world"
EE = "world/ee"
CAMERA = "world/ee/camera"  # the Pinhole, at the camera's place in the flange frame
IMAGE = "world/ee/camera/image"
ARM = "world/arm"
CUP = "world/cup"
_IMAGE_PLANE_M = 0.2  # how far in front of the camera the image is drawn in 3-D


def eye(
    position: tuple[float, float, float] = (1.5, -1.2, 1.0), look_target: tuple[float, float, float] = (0.3, 0.0, 0.15)
) -> Any:
    """A 3-D view's starting eye [m, base frame]: by default in front of the arm and to its right."""
    import rerun.blueprint as rrb

    return rrb.EyeControls3D(position=position, look_target=look_target, eye_up=(0.0, 0.0, 1.0))


def arm_path(body: str) -> str:
    """The entity of one arm body (link1 ... link6, flange; base is static)."""
    return f"{ARM}/{body}"


def _rgb(rgba: tuple[float, ...]) -> tuple[int, int, int]:
    return (round(rgba[0] * 255), round(rgba[1] * 255), round(rgba[2] * 255))


def log_arm_static(rr: Any, rec: Any) -> None:
    """The arm's geoms, each in its body's frame (the base's in the world)."""
    from demotape.robot.kinematics import arm_geoms
    from demotape.robot.types import FloatArray

    groups: dict[tuple[str, str], list[Any]] = defaultdict(list)
    for g in arm_geoms():
        groups[(g.body, g.kind)].append(g)
    for (body, kind), geoms in groups.items():
        path = f"{arm_path(body)}/{kind}"
        quats = [g.quat for g in geoms]
        colors = [_rgb(g.rgba) for g in geoms]
        if kind == "cylinder":
            arch = rr.Cylinders3D(
                lengths=[2 * g.size[1] for g in geoms],
                radii=[g.size[0] for g in geoms],
                centers=[g.pos for g in geoms],
                quaternions=quats,
                colors=colors,
                fill_mode="solid",
            )
        elif kind == "capsule":
            # Rerun's capsule runs from its origin along +z; MuJoCo's is centred on its position.
            from demotape.robot._geometry import matrix_from_quat_xyzw

            starts: list[FloatArray] = [
                np.asarray(g.pos) - matrix_from_quat_xyzw(np.asarray(g.quat)) @ [0, 0, g.size[1]] for g in geoms
            ]
            arch = rr.Capsules3D(
                lengths=[2 * g.size[1] for g in geoms],
                radii=[g.size[0] for g in geoms],
                translations=starts,
                quaternions=quats,
                colors=colors,
                fill_mode="solid",
            )
        else:
            arch = rr.Boxes3D(
                half_sizes=[g.size for g in geoms],
                centers=[g.pos for g in geoms],
                quaternions=quats,
                colors=colors,
                fill_mode="solid",
            )
        rec.log(path, arch, static=True)


def arm_transforms(joints: npt.NDArray[np.float64]) -> dict[str, tuple[npt.NDArray[np.float64], ...]]:
    """Per arm body: (translations N x 3, quaternions N x 4 xyzw) for N rows of joint positions [rad]."""
    from demotape.robot.kinematics import ARM_BODIES, link_poses, quats_xyzw

    poses = link_poses(joints)
    quats = quats_xyzw(poses[:, :, :3, :3])
    return {body: (poses[:, b, :3, 3], quats[:, b]) for b, body in enumerate(ARM_BODIES)}


def log_camera_static(rr: Any, rec: Any, width: int, height: int, fovy_deg: float) -> None:
    """The flange axes and the eye-in-hand camera as a Pinhole (RDF: x image-right, y image-down, z out)."""
    from demotape.robot.kinematics import camera_offset_m

    rec.log(
        f"{EE}/axes",
        rr.Arrows3D(vectors=np.eye(3) * 0.08, colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)]),
        static=True,
    )
    rec.log(CAMERA, rr.Transform3D(translation=camera_offset_m()), static=True)
    rec.log(
        CAMERA,
        rr.Pinhole(
            focal_length=height / 2 / float(np.tan(np.radians(fovy_deg) / 2)),  # fovy is the vertical field of view
            width=width,
            height=height,
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=_IMAGE_PLANE_M,
        ),
        static=True,
    )


def log_cup_static(rr: Any, rec: Any) -> None:
    """The cup's body, in the cup's frame (its base centre)."""
    from demotape.robot._mjcf import CUP_HEIGHT_M, CUP_RADIUS_M

    rec.log(
        f"{CUP}/body",
        rr.Cylinders3D(
            lengths=[CUP_HEIGHT_M],
            radii=[CUP_RADIUS_M],
            centers=[[0, 0, CUP_HEIGHT_M / 2]],
            colors=[(217, 31, 26)],
            fill_mode="solid",
        ),
        static=True,
    )


def log_workspace(rr: Any, rec: Any, ws: dict[str, Any]) -> None:
    """The safety volumes as translucent wireframes: spheres, cylinders, and planes as 1.6 m squares."""
    colour = (120, 200, 255, 80)
    spheres = ws.get("sphere", [])
    if spheres:
        rec.log(
            f"{WORLD}/workspace/spheres",
            rr.Ellipsoids3D(
                centers=[s["center"] for s in spheres],
                radii=[s["radius"] for s in spheres],
                colors=[colour],
                fill_mode="majorwireframe",
            ),
            static=True,
        )
    cylinders = ws.get("cylinder", [])
    if cylinders:
        rec.log(
            f"{WORLD}/workspace/cylinders",
            rr.Cylinders3D(
                centers=[c["center"] for c in cylinders],
                lengths=[2 * c["half_length"] for c in cylinders],
                radii=[c["radius"] for c in cylinders],
                quaternions=[_quat_z_to(np.asarray(c.get("axis", [0, 0, 1]), dtype=float)) for c in cylinders],
                colors=[colour],
                fill_mode="majorwireframe",
            ),
            static=True,
        )
    planes = ws.get("plane", [])
    if planes:
        rec.log(
            f"{WORLD}/workspace/planes",
            rr.Boxes3D(
                centers=[p["point"] for p in planes],
                half_sizes=[[0.8, 0.8, 0.0005]] * len(planes),
                quaternions=[_quat_z_to(np.asarray(p["normal"], dtype=float)) for p in planes],
                colors=[colour],
                fill_mode="majorwireframe",
            ),
            static=True,
        )


def _quat_z_to(axis: npt.NDArray[np.float64]) -> list[float]:
    """Quaternion (x, y, z, w) turning +z onto `axis`."""
    a = axis / np.linalg.norm(axis)
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, a))
    if c < -0.999999:
        return [1.0, 0.0, 0.0, 0.0]
    v = np.cross(z, a)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()
