"""The MJCF a dynamic world (`physics = "dynamic"`) adds to the kinematic one: gravity, the arm's joint servos,
the objects' free joints, masses and friction, the colliding table and tool, the wrist force/torque sensor.

Only the table, the objects and the tool collide; the arm's links and the flange plate do not (as in the
kinematic world). The servo constants here are the sim's, chosen to track a UR5e-like arm within millimetres
in free space (tests/robot/test_dynamic.py measures it); the joint torque limits are the UR5e's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..arm import JOINT_NAMES
from ._tool import COLLIDE, FT_SITE, finger_exclude, gripper_actuators

if TYPE_CHECKING:
    from ..task.rig import ToolSpec
    from ..task.spec import Part, SceneObject

# The UR e-Series controller's rate: MuJoCo steps at 500 Hz.
TIMESTEP_S = 0.002
DEFAULT_MASS_KG = 0.2
DEFAULT_FRICTION = 0.8
# UR5e joint torque limits [N m] (Universal Robots, "Max. joint torques": size-3 joints 150, size-1 joints 28).
JOINT_TORQUE_NM = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
# The joint servos' stiffness [N m/rad] and damping [N m s/rad], and each joint's reflected motor inertia
# [kg m^2] (armature): the servo tracks a setpoint and its velocity (robot/sim/physics.py).
SERVO_KP = (1000.0, 1000.0, 700.0, 100.0, 100.0, 100.0)
SERVO_KV = (30.0, 30.0, 20.0, 2.0, 2.0, 2.0)
ARMATURE = (0.3, 0.3, 0.2, 0.1, 0.1, 0.1)
# The table's friction; an object's own (priority 1) wins its contacts with the table and the tool.
TABLE_FRICTION = "0.6 0.005 0.0001"


def option() -> str:
    """The <option> of a dynamic world: gravity, 500 Hz, elliptic friction cones (a gripped object slips
    less), the implicit-in-velocity integrator (the servos' damping); and the geoms' default: no collisions
    (the arm's links, the flange plate), the table, the objects and the tool saying otherwise."""
    return (
        f'<option timestep="{TIMESTEP_S}" gravity="0 0 -9.81" integrator="implicitfast" cone="elliptic" '
        'impratio="10"/>\n  <default><geom contype="0" conaffinity="0"/></default>'
    )


def joint_extra(index: int) -> str:
    """A dynamic arm joint's extra attributes: its motor's reflected inertia."""
    return f' armature="{ARMATURE[index]:g}"'


def actuators(tool: ToolSpec | None) -> str:
    """The arm's joint servos (force = kp (ctrl - q) - kv qdot, ctrl carrying the velocity feed-forward) and the
    gripper's fingers."""
    arm = []
    for name, kp, kv, tau in zip(JOINT_NAMES, SERVO_KP, SERVO_KV, JOINT_TORQUE_NM, strict=True):
        arm.append(
            f'<general name="servo_{name}" joint="{name}" gainprm="{kp:g}" biastype="affine" '
            f'biasprm="0 {-kp:g} {-kv:g}" forcelimited="true" forcerange="{-tau:g} {tau:g}"/>'
        )
    return "<actuator>" + "".join(arm) + gripper_actuators(tool) + "</actuator>"


def sensors(wrench: bool) -> str:
    """The wrist force/torque sensor: MuJoCo force and torque sensors on the tool mount's site."""
    if not wrench:
        return ""
    return f'<sensor><force name="ft_force" site="{FT_SITE}"/><torque name="ft_torque" site="{FT_SITE}"/></sensor>'


def contact_extra(tool: ToolSpec | None) -> str:
    """The <contact> block: the gripper's fingers do not collide with each other."""
    exclude = finger_exclude(tool)
    return f"<contact>{exclude}</contact>" if exclude else ""


def _volume(part: Part) -> float:
    import math

    if part.shape == "box":
        return part.size[0] * part.size[1] * part.size[2]
    if part.shape == "cylinder":
        return math.pi * part.size[0] ** 2 * part.size[1]
    return 4.0 / 3.0 * math.pi * part.size[0] ** 3


def _extent(part: Part) -> tuple[float, float, float]:
    """The part's full extents along x, y, z [m]."""
    if part.shape == "box":
        return (part.size[0], part.size[1], part.size[2])
    if part.shape == "cylinder":
        return (2 * part.size[0], 2 * part.size[0], part.size[1])
    return (2 * part.size[0],) * 3


def inertial(obj: SceneObject) -> str:
    """The object's <inertial>: its mass [kg] at its parts' volume-weighted centre, with the inertia of a solid
    box of its body's extents (a cup's solid cylinder, say)."""
    mass = DEFAULT_MASS_KG if obj.mass is None else obj.mass
    volumes = [_volume(p) for p in obj.parts]
    total = sum(volumes) or 1.0
    com = [sum(v * p.center[i] for v, p in zip(volumes, obj.parts, strict=True)) / total for i in range(3)]
    ex, ey, ez = _extent(obj.parts[0])
    diag = (mass / 12 * (ey**2 + ez**2), mass / 12 * (ex**2 + ez**2), mass / 12 * (ex**2 + ey**2))
    pos = " ".join(f"{c:.6g}" for c in com)
    return f'<inertial pos="{pos}" mass="{mass:.6g}" diaginertia="{" ".join(f"{d:.6g}" for d in diag)}"/>'


def object_attrs(obj: SceneObject) -> str:
    """A dynamic object's geoms' extra attributes: they collide, with the object's friction winning."""
    friction = DEFAULT_FRICTION if obj.friction is None else obj.friction
    return f'{COLLIDE} priority="1" friction="{friction:.6g} 0.005 0.0001"'


def free_joint(obj: SceneObject) -> str:
    """A movable object's free joint (a fixed object has none: a mocap body the tool collides with)."""
    return "" if obj.fixed else f'<freejoint name="{obj.name}_free"/>'


def object_names(objects: Sequence[SceneObject]) -> tuple[str, ...]:
    """The objects that move under the physics (free joints)."""
    return tuple(o.name for o in objects if not o.fixed)
