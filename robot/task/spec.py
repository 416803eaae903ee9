"""A task spec's types and its stored layout (docs/tasks.md); `task.load_task` reads and validates one.

The TOML layout is also the stored one: `task_to_dict` writes it, `_task_check.build_task` reads it back, so
a session's copy of its task is a spec file's content. No simulator is imported here.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from typing import Any

from ..config import TeacherConfig
from ..errors import RobotError
from .goal import GoalSpec
from .rig import CameraSpec, ToolSpec, WrenchSpec
from .scene import VariationSpec
from .stages import Stage, stage_to_dict

TASK_FORMAT_VERSION = 1
DEFAULT_TASK = "cup"
SHAPES = ("box", "cylinder", "sphere")


class TaskError(RobotError):
    """A task spec that cannot be used; `lines` holds one line per bad value."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("\n".join(lines))
        self.lines = lines


@dataclass(frozen=True)
class Part:
    """A primitive geom of an object, in the object's frame (z up from where it stands on the table).

    Attributes:
        name: the geom's name (unique within the object).
        shape: "box", "cylinder" (axis along z) or "sphere".
        size: box: x, y, z extents [m]; cylinder: radius, height [m]; sphere: radius [m].
        center: the geom's centre in the object's frame [m].
        rgba: colour, 4 numbers in [0, 1].
    """

    name: str
    shape: str
    size: tuple[float, ...]
    center: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Movable:
    """How far the teacher may move an object between demos (each range [low, high]; None: fixed).

    Attributes:
        x: range of the object's x on the table [m], base frame.
        y: range of its y [m].
        yaw_deg: range of its turn about the vertical [deg].
    """

    x: tuple[float, float] | None = None
    y: tuple[float, float] | None = None
    yaw_deg: tuple[float, float] | None = None


@dataclass(frozen=True)
class SceneObject:
    """One object standing on the table.

    Attributes:
        name: unique in the scene (the goal's `target` names one).
        parts: its geoms; the first is the object's body (standing on the table), the rest are details.
        position: where it stands on the table, (x, y) [m], base frame.
        yaw_deg: its turn about the vertical [deg].
        movable: how the teacher may move it between demos, or None.
        mjcf: extra MJCF geoms (text of the file the spec named), added to the body as they are.
        mass: its mass in a dynamic world [kg] (None: 0.2).
        friction: its sliding friction coefficient in a dynamic world (None: 0.8).
        fixed: in a dynamic world, it does not move (a button's housing, a shelf): no free joint; the tool
            still collides with it.
    """

    name: str
    parts: tuple[Part, ...]
    position: tuple[float, float]
    yaw_deg: float = 0.0
    movable: Movable | None = None
    mjcf: str | None = None
    mass: float | None = None
    friction: float | None = None
    fixed: bool = False


@dataclass(frozen=True)
class StartSpec:
    """Where the scripted teacher starts its demos, in the goal's frame.

    Attributes:
        lateral_m: range of the start's distance across the view from the line of sight [m].
        lateral_spread: how that distance is drawn: None ("distance") evenly over the distance, which crowds
            starts near the line of sight; "area" evenly over the ring's area, as many starts per square cm at
            its outer edge as at its inner one.
        standoff_m: range of its distance from the goal point along the view [m].
        tilt_deg: largest start tilt of the optical axis from the view [deg].
        yaw_deg: largest start turn about the optical axis [deg].
        move_probability: chance the movable objects move between two demos.
        tilt_jitter_deg: the spread of the start's tilt about the tilt that points the camera at the target
            (the std of a random tilt added to it) [deg]; None: 5, as before the key existed. Larger puts the
            target nearer the image's edge at more starts (it stays in view).
    """

    lateral_m: tuple[float, float] = (0.06, 0.32)
    standoff_m: tuple[float, float] = (0.12, 0.45)
    tilt_deg: float = 30.0
    yaw_deg: float = 90.0
    move_probability: float = 0.5
    lateral_spread: str | None = None
    tilt_jitter_deg: float | None = None


@dataclass(frozen=True)
class StartPose:
    """An evaluation start pose (`[[poses.SET]]`, docs/tasks.md): where a deployment trial starts the camera.

    Attributes:
        name: unique in its set (a deploy report keys its rows, and a trial its seed, by it).
        offset: the flange's offset from the task's goal in the goal frame (x, y across the view, z back along
            it: for the cup, the base frame) [m].
        tilt: its tilt about the goal frame's x and y [deg].
        yaw: its yaw about the optical axis [deg].
        target_xy: where the pose places the target on the table, base frame [m]; None: where the deployment
            puts it (DAgger's training-distribution starts place it).
    """

    name: str
    offset: tuple[float, ...]
    tilt: tuple[float, ...] = (0.0, 0.0)
    yaw: float = 0.0
    target_xy: tuple[float, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The stored layout (a task spec's `[[poses.SET]]` table, a pose file's entry, a deploy session's
        `trial` metadata): `cup_xy` only where the pose places the target."""
        out: dict[str, Any] = {"name": self.name, "offset": list(self.offset), "tilt": list(self.tilt), "yaw": self.yaw}
        if self.target_xy is not None:
            out["cup_xy"] = list(self.target_xy)
        return out


@dataclass(frozen=True)
class Task:
    """A task spec, validated (see `load_task`).

    Attributes:
        name: the task's name (what sessions, shards and checkpoints carry).
        description: one line for `demotape tasks`.
        objects: the scene's objects.
        goal: the goal test, relative to the target object.
        start: the demo start distribution.
        poses: the evaluation start poses by set name ("default", "holdout", ...).
        safety: the safety workspace in the workspace TOML layout, or None for the default workspace.
        home_joints: the arm's joints at the start of a session [rad], or None for the sim's home.
        sim: False for a task with no sim scene (a real arm only: success is the operator's judgement).
        source: where the spec came from ("builtin:NAME" or a file path).
        variation: the ranges the scene varies in between demos (`[variation]`), or None: one scene.
        recipe: study preset fields this task is taught with (`[recipe]`, docs/tasks.md), or None: the
            preset's own. Not part of the digest: a recipe changes how policies are trained, not the task.
        physics: "kinematic" (the arm moves as commanded, nothing collides) or "dynamic" (MuJoCo steps the arm
            and the objects at 500 Hz; the tool touches them): robot/task/rig.py.
        tool: the tool on the flange (`[tool]`), or None: the camera alone.
        wrench: the wrist force/torque sensor (`[wrench]`, dynamic tasks), or None: no sensor.
        cameras: the cameras other than the wrist camera (`[[camera]]`).
        stages: the trial's stages in order (`[[stage]]`, robot/task/stages.py), or (): the one stage is
            `goal` (`world.task_stages`).
    """

    name: str
    description: str
    objects: tuple[SceneObject, ...]
    goal: GoalSpec
    start: StartSpec
    poses: dict[str, tuple[StartPose, ...]]
    safety: dict[str, Any] | None = None
    home_joints: tuple[float, ...] | None = None
    sim: bool = True
    source: str = ""
    variation: VariationSpec | None = None
    recipe: dict[str, Any] | None = None
    physics: str = "kinematic"
    tool: ToolSpec | None = None
    wrench: WrenchSpec | None = None
    cameras: tuple[CameraSpec, ...] = ()
    stages: tuple[Stage, ...] = ()

    @property
    def dynamic(self) -> bool:
        """True where MuJoCo steps the world's physics (`physics = "dynamic"`)."""
        return self.physics == "dynamic"

    @property
    def target(self) -> SceneObject:
        """The goal's target object."""
        return next(o for o in self.objects if o.name == self.goal.target)

    def pose_set(self, name: str) -> list[StartPose]:
        """One of the task's pose sets.

        Raises:
            TaskError: the task has no set of that name.
        """
        if name not in self.poses:
            raise TaskError([f"task {self.name}: no pose set {name!r}; it has {', '.join(sorted(self.poses))}"])
        return list(self.poses[name])

    def teacher_config(self, base: TeacherConfig | None = None) -> TeacherConfig:
        """`base` (default: today's teacher) with this task's start distribution, target range and hold."""
        base = base or TeacherConfig()
        mov = self.target.movable or Movable()
        x, y = self.target.position
        return replace(
            base,
            target_x=mov.x or (x, x),
            target_y=mov.y or (y, y),
            start_offset_m=self.start.lateral_m,
            start_offset_by_area=self.start.lateral_spread == "area",
            start_height_m=self.start.standoff_m,
            start_tilt_deg=self.start.tilt_deg,
            start_tilt_jitter_deg=base.start_tilt_jitter_deg
            if self.start.tilt_jitter_deg is None
            else self.start.tilt_jitter_deg,
            start_yaw_deg=self.start.yaw_deg,
            move_target_probability=self.start.move_probability,
            goal_hold_s=self.goal.hold_s,
        )

    def workspace(self) -> Any:
        """The task's safety workspace (`safety.Workspace`)."""
        from ..safety import Workspace, load_workspace

        return load_workspace() if self.safety is None else Workspace.from_dict(self.safety)

    def to_dict(self) -> dict[str, Any]:
        """The whole spec in its TOML layout as plain values (what sessions, shards and checkpoints store)."""
        return json.loads(json.dumps(task_to_dict(self)))

    def digest(self) -> str:
        """A short content hash of the spec: `source` left out (the same spec from two paths is one task), and
        `recipe` (a recipe measured later does not make the sessions and policies of the task another task's)."""
        d = self.to_dict()
        d.pop("source", None)
        d.pop("recipe", None)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]

    def identity(self) -> dict[str, str]:
        """What a shard or checkpoint records of the task: name, digest, source."""
        return {"name": self.name, "digest": self.digest(), "source": self.source}


def task_to_dict(task: Task) -> dict[str, Any]:
    """The task in its TOML layout as plain values (stored in sessions, shards and checkpoints)."""
    objects = []
    for o in task.objects:
        body, *parts = o.parts
        d: dict[str, Any] = {
            "name": o.name,
            "shape": body.shape,
            "size": list(body.size),
            "rgba": list(body.rgba),
            "position": list(o.position),
            "yaw_deg": o.yaw_deg,
        }
        if o.movable is not None:
            d["movable"] = {k: list(v) for k, v in vars(o.movable).items() if v is not None}
        if parts:
            d["part"] = [
                {"name": p.name, "shape": p.shape, "size": list(p.size), "center": list(p.center), "rgba": list(p.rgba)}
                for p in parts
            ]
        if o.mjcf is not None:
            d["mjcf_text"] = o.mjcf
        for key, value in (("mass", o.mass), ("friction", o.friction)):
            if value is not None:  # left out when absent: a task without them keeps its digest
                d[key] = value
        if o.fixed:
            d["fixed"] = True
        objects.append(d)
    out: dict[str, Any] = {
        "format_version": TASK_FORMAT_VERSION,
        "name": task.name,
        "description": task.description,
        "sim": task.sim,
        "scene": {"object": objects},
        "goal": {k: v for k, v in task.goal.to_dict().items() if v is not None},
        "start": {k: list(v) if isinstance(v, tuple) else v for k, v in vars(task.start).items() if v is not None},
        "poses": {k: [p.to_dict() for p in v] for k, v in task.poses.items()},
        "source": task.source,
    }
    if task.home_joints is not None:
        out["home_joints"] = list(task.home_joints)
    if task.safety is not None:
        out["safety"] = task.safety
    if task.variation is not None:  # left out when absent: a task without variation keeps its digest
        out["variation"] = task.variation.to_dict()
    if task.recipe is not None:
        out["recipe"] = dict(task.recipe)
    # Left out where a task has none: today's tasks keep their stored layout and digests.
    if task.physics != "kinematic":
        out["physics"] = task.physics
    if task.tool is not None:
        out["tool"] = task.tool.to_dict()
    if task.wrench is not None:
        out["wrench"] = task.wrench.to_dict()
    if task.cameras:
        out["camera"] = [c.to_dict() for c in task.cameras]
    if task.stages:
        out["stage"] = [stage_to_dict(s) for s in task.stages]
    return out
