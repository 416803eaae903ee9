"""The tool on the flange of a dynamic world (`[tool]`) as MJCF: a probe, a pusher or a parallel-jaw gripper, on
a `tool` body whose origin is the tool mount (UR `tool0`, the flange origin, its axes), where the wrist
force/torque sensor's site sits.

What the wrist camera sees of it: the camera stays on the flange's axis (0, 0, 0.031) looking along +z, so a
tool on that axis would fill the middle of every image. As a real wrist camera is mounted beside the tool, the
tool's axis is `TOOL_OFFSET_M` off the flange's axis towards the flange's +y, which is down in the wrist image:
an adapter plate behind the camera's plane carries it, and the camera sees the tool's far end (a 12 cm probe's
last 3 cm and its ball, a pusher's paddle, a gripper's fingertips and what they hold) along the bottom of the
image, the middle of the view free (tests/robot/test_dynamic.py checks it for each kind).
"""

from __future__ import annotations

from ..task.rig import ToolSpec

# The tool's axis, off the flange's axis along the flange's +y (down in the wrist image) [m]: the camera's
# 60-degree view (30 degrees each side) first meets it 0.05 / tan(30) = 8.7 cm in front of the flange.
TOOL_OFFSET_M = 0.05
# Where the tool starts along the flange's z [m]: the flange plate's front face (robot/sim/_mjcf.py).
TOOL_BASE_M = 0.03
TOOL_BODY = "tool"
FT_SITE = "ft"
COLLIDE = 'contype="1" conaffinity="1"'
FINGERS = ("finger_left", "finger_right")
# The palm's height along z [m]: it sits behind the camera's plane, beside the flange plate, and the fingers
# hang from its front face (the flange plate's).
PALM_HEIGHT_M = 0.03
# The finger servo reaches its full force `grip_force` this far from its target [m] (an object that stops the
# fingers 1 cm short of closed is squeezed with the whole grip force).
FINGER_FULL_FORCE_M = 0.01
# The tool's contacts (its priority makes them win over the table's and the objects'): friction (sliding,
# torsional, rolling) and a soft contact, as a rubber-tipped tool's (MuJoCo's time constant 0.1 s, the default
# 0.02 is a rigid one): a few millimetres of give under tens of newtons, which makes a contact's force build up
# over a control tick rather than jump (robot/sim/poke.py measures by how much).
_CONTACT = 'friction="1.0 0.005 0.0001" solref="0.1 1" priority="2"'
# A gripper's fingers are rigid pads: soft ones would sink into what they squeeze.
_FINGER_CONTACT = 'friction="1.0 0.005 0.0001" priority="2"'


def _f(x: float) -> str:
    return f"{x:.6g}"


def _geom(kind: str, rgba: str, mass: float, contact: str = _CONTACT, **attrs: str) -> str:
    extra = " ".join(f'{k}="{v}"' for k, v in attrs.items())
    return f'<geom type="{kind}" {extra} mass="{_f(mass)}" rgba="{rgba}" {contact} {COLLIDE}/>'


def _adapter(tool: ToolSpec, rgba: str, mass: float) -> str:
    """The plate from the flange to the offset tool axis, behind the camera's plane (z < 0.031)."""
    half_y = (TOOL_OFFSET_M + 0.015) / 2
    return _geom(
        "box", rgba, mass, size=f"0.02 {_f(half_y)} {_f(TOOL_BASE_M / 2)}", pos=f"0 {_f(half_y)} {_f(TOOL_BASE_M / 2)}"
    )


def _rod(tool: ToolSpec, rgba: str, mass: float, end_z: float) -> str:
    y = _f(TOOL_OFFSET_M)
    return _geom("cylinder", rgba, mass, fromto=f"0 {y} {_f(TOOL_BASE_M)} 0 {y} {_f(end_z)}", size=_f(tool.radius))


def tip_radius(tool: ToolSpec) -> float:
    """A probe's ball tip radius [m]."""
    return 1.5 * tool.radius


def _probe(tool: ToolSpec, rgba: str) -> str:
    r = tip_radius(tool)
    tip = _geom("sphere", rgba, 0.3 * tool.mass, size=_f(r), pos=f"0 {_f(TOOL_OFFSET_M)} {_f(tool.length - r)}")
    return _adapter(tool, rgba, 0.2 * tool.mass) + _rod(tool, rgba, 0.5 * tool.mass, tool.length - r) + tip


def _pusher(tool: ToolSpec, rgba: str) -> str:
    """A rod ending in a paddle `width` wide across the flange's x, its flat faces along the flange's y."""
    half_z = 0.02
    paddle = _geom(
        "box",
        rgba,
        0.3 * tool.mass,
        size=f"{_f(tool.width / 2)} 0.005 {_f(half_z)}",
        pos=f"0 {_f(TOOL_OFFSET_M)} {_f(tool.length - half_z)}",
    )
    return _adapter(tool, rgba, 0.2 * tool.mass) + _rod(tool, rgba, 0.5 * tool.mass, tool.length - half_z) + paddle


def _gripper(tool: ToolSpec, rgba: str) -> str:
    """A palm across the flange's x and two fingers closing along it; each finger's slide joint is how far its
    inner face is from the tool's axis, 0 (closed) to stroke / 2."""
    y, palm_z = _f(TOOL_OFFSET_M), TOOL_BASE_M - PALM_HEIGHT_M / 2  # behind the camera's plane
    palm = _geom(
        "box",
        rgba,
        0.5 * tool.mass,
        size=f"{_f(tool.width / 2)} 0.02 {_f(PALM_HEIGHT_M / 2)}",
        pos=f"0 {y} {_f(palm_z)}",
    )
    finger_top = TOOL_BASE_M
    half_len = max(tool.length - finger_top, 0.01) / 2
    fingers = []
    for name, side in zip(FINGERS, (-1.0, 1.0), strict=True):
        box = _geom(
            "box",
            rgba,
            0.15 * tool.mass,
            _FINGER_CONTACT,
            size=f"{_f(tool.radius)} 0.012 {_f(half_len)}",
            pos=f"{_f(side * tool.radius)} 0 0",
        )
        fingers.append(
            f'<body name="{name}" pos="0 {y} {_f(finger_top + half_len)}" gravcomp="1">'
            f'<joint name="{name}" type="slide" axis="{_f(side)} 0 0" range="0 {_f(tool.stroke / 2)}" '
            f'damping="1" armature="0.02"/>{box}</body>'
        )
    return _adapter(tool, rgba, 0.2 * tool.mass) + palm + "".join(fingers)


def tool_body(tool: ToolSpec | None) -> str:
    """The `tool` body (in the flange body), holding the force/torque site and the tool's geoms (none: only the
    site, so the sensor reads nothing but its own errors)."""
    site = f'<site name="{FT_SITE}" size="0.004"/>'
    if tool is None:
        return f'<body name="{TOOL_BODY}" gravcomp="1">{site}</body>'
    rgba = " ".join(_f(c) for c in tool.rgba)
    geoms = {"probe": _probe, "pusher": _pusher, "gripper": _gripper}[tool.kind](tool, rgba)
    return f'<body name="{TOOL_BODY}" gravcomp="1">{site}{geoms}</body>'


def gripper_actuators(tool: ToolSpec | None) -> str:
    """A position servo per finger, its force limited to the grip force (none without a gripper)."""
    if tool is None or not tool.has_gripper:
        return ""
    kp = tool.grip_force / FINGER_FULL_FORCE_M
    out = []
    for name in FINGERS:
        out.append(
            f'<position name="{name}" joint="{name}" kp="{_f(kp)}" kv="{_f(0.005 * kp)}" '
            f'ctrlrange="0 {_f(tool.stroke / 2)}" forcelimited="true" '
            f'forcerange="{_f(-tool.grip_force)} {_f(tool.grip_force)}"/>'
        )
    return "".join(out)


def finger_exclude(tool: ToolSpec | None) -> str:
    """The fingers do not collide with each other (closed on nothing, they meet at the axis)."""
    if tool is None or not tool.has_gripper:
        return ""
    return f'<exclude body1="{FINGERS[0]}" body2="{FINGERS[1]}"/>'
