"""The privileged world snapshot the goal test reads (`robot.task.stages.WorldState`), from the sim's state.

In a dynamic world: each object where the physics has it, the wrist sensor's latest sample, the gripper's
opening, and from MuJoCo's contacts (those of the last physics step) which objects the tool touches and
which both fingers touch (held). In a kinematic world: the objects' mocap poses, no wrench, no contacts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..task.world import ObjectPose, WorldState
from ..types import Pose
from ._tool import FINGERS, TOOL_BODY
from .physics import Physics, _subtree


def contacts(model: Any, data: Any, objects: dict[int, str], gripper: bool) -> tuple[frozenset[str], frozenset[str]]:
    """(the objects any tool body touches, the objects both fingers touch) in `data`'s contacts; `objects`
    maps each object's body id to its name, `gripper` says whether the tool has fingers."""
    tool = _subtree(model, int(model.body(TOOL_BODY).id))
    fingers = {int(model.body(name).id): name for name in FINGERS} if gripper else {}
    touching: set[str] = set()
    by_finger: dict[str, set[str]] = {name: set() for name in fingers.values()}
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])
        for mine, other in ((b1, b2), (b2, b1)):
            if mine in tool and other in objects:
                touching.add(objects[other])
                if mine in fingers:
                    by_finger[fingers[mine]].add(objects[other])
    held = set.intersection(*by_finger.values()) if len(by_finger) == len(FINGERS) else set()
    return frozenset(touching), frozenset(held)


def world_state(
    model: Any, data: Any, objects: Mapping[str, ObjectPose], flange: Pose, physics: Physics | None
) -> WorldState:
    """The snapshot of a sim's world now (see the module's docstring): `objects` its objects' poses, `flange`
    the flange's, `physics` the dynamic world's stepping (None: a kinematic world)."""
    if physics is None:
        return WorldState(objects, flange)
    ids = {int(model.body(name).id): name for name in objects}
    touching, held = contacts(model, data, ids, physics.has_gripper)
    sample = physics.last_sample
    wrench = None if sample is None else sample.wrench
    return WorldState(objects, flange, wrench, physics.opening(), touching, held)
