"""The 3-D scene of a session: the arm, the flange with its camera (a Pinhole with the image on it), the task's
objects and the safety workspace. Entity paths are listed in docs/player.md.

The objects are drawn from the session's task spec (`task_spec` metadata; the cup task for sessions without
one): each part a box, cylinder or sphere in its object's frame. The goal's target stands under `world/cup`,
placed over time by the recorded /world/cup_pose (the target's pose, whatever the task); the other objects
stand where the spec puts them (their moves are not recorded).

Every part has a static half (logged once: geoms, the pinhole, wireframes) and a per-tick half (transforms,
images), logged in bulk with `send_columns` by the session view and row by row by a live logger.
"""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .errors import PlayerError

if TYPE_CHECKING:
    from demotape.robot.task.load import SceneObject, Task

WORLD = "world"
EE = "world/ee"
CAMERA = "world/ee/camera"  # the Pinhole, at the camera's place in the flange frame
IMAGE = "world/ee/camera/image"
ARM = "world/arm"
TARGET = "world/cup"  # the task's target object (the cup task's cup), placed by /world/cup_pose
OBJECTS = "world/objects"  # the task's other objects, by name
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
    from demotape.robot.sim.kinematics import arm_geoms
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
            from demotape.robot.geometry import matrix_from_quat_xyzw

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
    from demotape.robot.sim.kinematics import ARM_BODIES, link_poses, quats_xyzw

    poses = link_poses(joints)
    quats = quats_xyzw(poses[:, :, :3, :3])
    return {body: (poses[:, b, :3, 3], quats[:, b]) for b, body in enumerate(ARM_BODIES)}


def log_camera_static(rr: Any, rec: Any, width: int, height: int, fovy_deg: float) -> None:
    """The flange axes and the eye-in-hand camera as a Pinhole (RDF: x image-right, y image-down, z out)."""
    from demotape.robot.sim.kinematics import camera_offset_m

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


def session_task(metadata: dict[str, Any], where: str = "session") -> Task:
    """The task a session is of (its `task_spec`; the cup task for sessions without one).

    Raises:
        PlayerError: a stored spec that is not a usable task.
    """
    from demotape.dataset import DatasetError
    from demotape.dataset import session_task as read_task

    try:
        return read_task(metadata, where)
    except DatasetError as err:
        raise PlayerError(str(err)) from err


def yaw_quat(yaw_rad: float) -> list[float]:
    """Quaternion (x, y, z, w) of a turn about the vertical by `yaw_rad`."""
    return [0.0, 0.0, float(np.sin(yaw_rad / 2)), float(np.cos(yaw_rad / 2))]


def object_path(task: Task, obj: SceneObject, root: str = WORLD) -> str:
    """The entity of one of the task's objects: `ROOT/cup` for the goal's target, `ROOT/objects/NAME` else."""
    return f"{root}/cup" if obj.name == task.goal.target else f"{root}/objects/{obj.name}"


def _rgba(rgba: tuple[float, ...]) -> tuple[int, int, int, int]:
    return (*_rgb(rgba), round(rgba[3] * 255))


def log_object_parts(rr: Any, rec: Any, path: str, obj: SceneObject) -> None:
    """An object's parts, each at `PATH/PART` in the object's frame (z up from where it stands on the table)."""
    for part in obj.parts:
        colors, centers = [_rgba(part.rgba)], [part.center]
        if part.shape == "box":
            arch = rr.Boxes3D(
                half_sizes=[[v / 2 for v in part.size]], centers=centers, colors=colors, fill_mode="solid"
            )
        elif part.shape == "cylinder":
            radius, height = part.size
            arch = rr.Cylinders3D(lengths=[height], radii=[radius], centers=centers, colors=colors, fill_mode="solid")
        else:
            r = part.size[0]
            arch = rr.Ellipsoids3D(half_sizes=[[r, r, r]], centers=centers, colors=colors, fill_mode="solid")
        rec.log(f"{path}/{part.name}", arch, static=True)


def log_task_static(rr: Any, rec: Any, task: Task, root: str = WORLD) -> None:
    """The task's objects: the target's parts in its frame (`ROOT/cup`, which the recorded target pose
    places), every other object's parts and its place on the table as the spec gives it."""
    for obj in task.objects:
        path = object_path(task, obj, root)
        log_object_parts(rr, rec, path, obj)
        if obj.name != task.goal.target:
            x, y = obj.position
            pose = rr.Transform3D(translation=[x, y, 0.0], quaternion=yaw_quat(float(np.radians(obj.yaw_deg))))
            rec.log(path, pose, static=True)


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
                quaternions=[quat_z_to(np.asarray(c.get("axis", [0, 0, 1]), dtype=float)) for c in cylinders],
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
                quaternions=[quat_z_to(np.asarray(p["normal"], dtype=float)) for p in planes],
                colors=[colour],
                fill_mode="majorwireframe",
            ),
            static=True,
        )


def quat_z_to(axis: npt.NDArray[np.float64]) -> list[float]:
    """Quaternion (x, y, z, w) turning +z onto `axis`."""
    a = axis / np.linalg.norm(axis)
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, a))
    if c < -0.999999:
        return [1.0, 0.0, 0.0, 0.0]
    v = np.cross(z, a)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()
