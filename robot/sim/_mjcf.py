"""The MuJoCo world as MJCF text: a UR5e-like arm from primitive geoms, a table and a task's objects.

The arm's body frames follow the UR standard Denavit-Hartenberg table (as in MuJoCo Menagerie's UR5e and
Universal Robots' published parameters), so forward kinematics match a real UR5e: body i+1 sits at
Tz(d_i) Tx(a_i) Rx(alpha_i) in body i, whose hinge turns about its own z axis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..arm import JOINT_LIMITS, JOINT_NAMES, UR5E_DH
from . import _dynamic as _dyn
from ._tool import tool_body

if TYPE_CHECKING:
    from ..task.rig import CameraSpec, ToolSpec
    from ..task.spec import Part, SceneObject


@dataclass(frozen=True)
class DynamicWorld:
    """What a dynamic world (`physics = "dynamic"`) adds: the tool on the flange, and whether the wrist
    force/torque sensor is there (robot/sim/_dynamic.py)."""

    tool: ToolSpec | None = None
    wrench: bool = False


_LINK_RGBA = "0.62 0.68 0.74 1"
_JOINT_RGBA = "0.16 0.42 0.70 1"


def _quat_rx(alpha: float) -> str:
    """MJCF quaternion (w x y z) of a rotation by alpha about x."""
    return f"{math.cos(alpha / 2):.9f} {math.sin(alpha / 2):.9f} 0 0"


def _link_geom(a: float, d: float) -> str:
    """A capsule from this body's origin to the next one's, a joint housing at the origin."""
    housing = f'<geom type="cylinder" size="0.045 0.05" rgba="{_JOINT_RGBA}"/>'
    if math.hypot(a, d) < 1e-6:
        return housing
    # The next origin is at (a, 0, d) in this body's frame.
    return housing + (f'<geom type="capsule" fromto="0 0 0 {a:.6f} 0 {d:.6f}" size="0.035" rgba="{_LINK_RGBA}"/>')


def _arm_bodies(fovy_deg: float, flange_extra: str = "", dynamic: DynamicWorld | None = None) -> str:
    """Nested bodies of the six links, ending in the flange with its site and camera (and, in a dynamic world,
    the tool: the links gravity-compensated, as a UR's controller does, the joints with their motors' inertia)."""
    opening, closing = [], []
    pos, quat = "0 0 0", "1 0 0 0"
    comp = "" if dynamic is None else ' gravcomp="1"'
    for i, (row, name, (lo, hi)) in enumerate(zip(UR5E_DH, JOINT_NAMES, JOINT_LIMITS, strict=True)):
        joint_extra = "" if dynamic is None else _dyn.joint_extra(i)
        opening.append(
            f'<body name="link{i + 1}" pos="{pos}" quat="{quat}"{comp}>'
            f'<joint name="{name}" type="hinge" axis="0 0 1" range="{lo:.6f} {hi:.6f}"{joint_extra}/>'
            f"{_link_geom(row.a, row.d)}"
        )
        closing.append("</body>")
        pos, quat = f"{row.a:.6f} 0 {row.d:.6f}", _quat_rx(row.alpha)
    # The flange (UR "tool0"): z out of the tool. MuJoCo cameras look along their -z with +y up, so the
    # camera is turned by pi about x to look along the flange's +z.
    if dynamic is not None:
        flange_extra += tool_body(dynamic.tool)
    flange = (
        f'<body name="flange" pos="{pos}" quat="{quat}"{comp}>'
        '<site name="flange" size="0.005"/>'
        '<geom type="box" size="0.03 0.02 0.015" pos="0 0 0.015" rgba="0.15 0.15 0.15 1"/>'
        f'<camera name="eye_in_hand" pos="0 0 0.031" quat="0 1 0 0" fovy="{fovy_deg:.3f}"/>'
        f"{flange_extra}</body>"
    )
    return "".join(opening) + flange + "".join(reversed(closing))


def _num(x: float) -> str:
    """A number as MJCF text: the shortest form that reads back to the same float."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def _nums(values: Sequence[float]) -> str:
    return " ".join(_num(v) for v in values)


def _geom_size(part: Part) -> str:
    if part.shape == "box":
        return _nums([s / 2 for s in part.size])
    if part.shape == "cylinder":
        return _nums([part.size[0], part.size[1] / 2])
    return _nums(part.size)


def yaw_quat(yaw_rad: float) -> tuple[float, float, float, float]:
    """The MJCF (w, x, y, z) quaternion of a turn about the vertical."""
    return (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


def _object_body(obj: SceneObject, dynamic: bool = False) -> str:
    """A scene object as a mocap body (the teacher moves it between demos) of non-colliding geoms; in a dynamic
    world a body on a free joint (a fixed object: a mocap body) of colliding geoms, with its mass."""
    collide = _dyn.object_attrs(obj) if dynamic else 'contype="0" conaffinity="0"'
    geoms = []
    for i, part in enumerate(obj.parts):
        name = f"{obj.name}_{'body' if i == 0 else part.name}"
        geoms.append(
            f'<geom name="{name}" type="{part.shape}" size="{_geom_size(part)}" pos="{_nums(part.center)}" '
            f'rgba="{_nums(part.rgba)}" {collide}/>'
        )
    if obj.mjcf:
        geoms.append(obj.mjcf.strip())
    quat = "" if obj.yaw_deg == 0 else f' quat="{_nums(yaw_quat(math.radians(obj.yaw_deg)))}"'
    mocap = ' mocap="true"'
    if dynamic and not obj.fixed:
        mocap = ""
        geoms[:0] = [_dyn.free_joint(obj), _dyn.inertial(obj)]
    inner = "\n      ".join(geoms)
    return f'    <body name="{obj.name}"{mocap} pos="{_nums(obj.position)} 0"{quat}>\n      {inner}\n    </body>'


def world_mjcf(
    width: int,
    height: int,
    fovy_deg: float = 60.0,
    objects: Sequence[SceneObject] | None = None,
    scene_slots: int | None = None,
    cameras: Sequence[CameraSpec] = (),
    dynamic: DynamicWorld | None = None,
) -> str:
    """The MJCF of a task's scene: the arm, the table, the lights and the task's objects.

    Args:
        width: camera width [px].
        height: camera height [px].
        fovy_deg: camera vertical field of view [deg].
        objects: the scene's objects (default: the cup task's cup).
        scene_slots: None for the task's one scene; else a world that scene variation can change, with this
            many hidden distractor bodies (robot/sim/_look.py).
        cameras: the task's other cameras (`[[camera]]`), on the flange or in the world.
        dynamic: None for a kinematic world (the document every kinematic task has had); else what a dynamic
            world adds (its tool, its wrist sensor): robot/sim/_dynamic.py.

    Returns:
        The MJCF document as a string (also stored in every recording as an attachment).
    """
    if objects is None:
        from ..task.load import load_task

        objects = load_task().objects  # the paper's task
    bodies, extra_assets = _scene_mjcf(objects, scene_slots, dynamic is not None)
    if not cameras:
        return _world_document(width, height, fovy_deg, bodies, extra_assets, dynamic=dynamic)
    from ._cameras import cameras_mjcf, offscreen_size

    width, height = offscreen_size(width, height, cameras)
    bodies = "    " + cameras_mjcf(cameras, "world") + "\n" + bodies
    flange = cameras_mjcf(cameras, "flange")
    return _world_document(width, height, fovy_deg, bodies, extra_assets, flange, dynamic)


def _scene_mjcf(objects: Sequence[SceneObject], scene_slots: int | None, dynamic: bool) -> tuple[str, str]:
    """The scene's part of the world: (its bodies, its extra assets), the variation's distractors and
    materials too where `scene_slots` is not None (see world_mjcf)."""
    bodies = "\n".join(_object_body(o, dynamic) for o in objects)
    extra_assets = ""
    if scene_slots is not None:
        from ._look import assets_mjcf, distractor_bodies_mjcf

        extra_assets = "\n    " + assets_mjcf()
        if scene_slots:
            bodies += "\n" + distractor_bodies_mjcf(scene_slots)
    return bodies, extra_assets


def _world_document(
    width: int,
    height: int,
    fovy_deg: float,
    bodies: str,
    extra_assets: str,
    flange_extra: str = "",
    dynamic: DynamicWorld | None = None,
) -> str:
    """The MJCF document around the scene: the offscreen buffer [px], lights, floor, table and the arm with its
    camera (fovy [deg]), then the scene's `bodies`; `extra_assets` goes at the end of <asset>, `flange_extra`
    into the flange body; a dynamic world's option, colliding table, actuators and sensors (`dynamic`)."""
    option = '<option timestep="0.002" gravity="0 0 0"/>' if dynamic is None else _dyn.option()
    table = 'contype="0" conaffinity="0"'
    after = ""
    if dynamic is not None:
        table = f'{_dyn.COLLIDE} friction="{_dyn.TABLE_FRICTION}"'
        after = _dyn.actuators(dynamic.tool) + _dyn.sensors(dynamic.wrench) + _dyn.contact_extra(dynamic.tool)
    return f"""<mujoco model="demotape_world">
  <compiler angle="radian"/>
  {option}
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.78 0.72 0.62" rgb2="0.70 0.64 0.54" mark="edge" markrgb="0.5 0.45 0.4"/>
    <material name="table" texture="grid" texrepeat="12 12" reflectance="0"/>
    <material name="floor" rgba="0.3 0.3 0.32 1" reflectance="0"/>{extra_assets}
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 3" dir="0 0 -1" castshadow="false" diffuse="0.4 0.4 0.4"/>
    <geom name="floor" type="plane" size="4 4 0.1" pos="0 0 -0.75" material="floor"
          contype="0" conaffinity="0"/>
    <geom name="table" type="box" size="1.0 1.0 0.02" pos="0.3 0 -0.02" material="table"
          {table}/>
    <body name="base" pos="0 0 0">
      <geom type="cylinder" size="0.075 0.04" pos="0 0 0.04" rgba="{_JOINT_RGBA}"
            contype="0" conaffinity="0"/>
      {_arm_bodies(fovy_deg, flange_extra, dynamic)}
    </body>
{bodies}
  </worldbody>{after}
</mujoco>
"""
