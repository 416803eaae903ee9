"""The robot room's settings that other rooms and the CLI need without importing the sim or OpenCV: the
scripted teacher's (`TeacherConfig`, used by `teacher.ScriptedTeacher`), the backends' names and the sim
camera's sizes."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .errors import RobotError

BACKENDS = ("sim", "ur")  # open_robot's kinds: the MuJoCo sim, a UR arm over RTDE (backends.py)
CAMERA_SIZES_PX = (16, 4096)  # the sizes the sim renders a camera image at, each side [px]


def check_camera_size(field: str, size: int, error: type[Exception] = RobotError) -> None:
    """The check of every setting that sizes the sim's camera image (`RecordConfig.camera_size`, ...).

    Args:
        field: the setting, as the message names it ("RecordConfig.camera_size").
        size: its value [px].
        error: the error to raise (the setting's room's).

    Raises:
        error: `size` is outside `CAMERA_SIZES_PX`.
    """
    low, high = CAMERA_SIZES_PX
    if not low <= size <= high:
        raise error(f"{field} must be in [{low}, {high}] px, got {size}")


# Names the file format keeps from when every target was the paper's cup (docs/format.md, "Names"): a config's
# target_xy is stored as cup_xy in session metadata, reports and pose files, and so on. Code says target.
FORMAT_NAMES = {
    "target_xy": "cup_xy",
    "target_x": "cup_x",
    "target_y": "cup_y",
    "move_target_probability": "move_cup_probability",
    "max_target_angle_deg": "max_cup_angle_deg",
}


def as_stored(values: dict[str, Any]) -> dict[str, Any]:
    """A config's plain values under the file format's names (`FORMAT_NAMES`), in their order."""
    return {FORMAT_NAMES.get(key, key): value for key, value in values.items()}


@dataclass(frozen=True)
class TeacherConfig:
    """How the scripted teacher behaves; all times on the session clock.

    Attributes:
        max_linear: full-stick linear speed [m/s].
        max_angular: full-stick angular speed [rad/s].
        gain_linear: the teacher's proportional gain on position error [1/s].
        gain_angular: proportional gain on orientation error [1/s].
        deadzone: stick deadzone as a fraction of full deflection.
        noise: hand tremor, std of stick deflection per tick as a fraction of full deflection.
        reaction_delay_s: how stale the teacher's view of the error is [s].
        stick_lag_s: first-order time constant of the hand on the stick [s].
        goal_hold_s: how long the goal must hold before releasing the button [s].
        demo_timeout_s: give up on a demo (release the button) after this long [s].
        reposition_s: range of the paused repositioning time [s].
        move_target_probability: chance the target is moved during a repositioning.
        target_x: range of target positions along x [m] (base frame).
        target_y: range of target positions along y [m].
        start_offset_m: range of horizontal start offsets from the target's axis [m].
        start_offset_by_area: draw the offset so starts spread evenly over the ring's area (as many per square
            cm at its outer edge as at its inner one) rather than evenly over the distance (which crowds them
            near the axis).
        start_height_m: range of start heights above the target's top [m].
        start_tilt_deg: largest start tilt of the camera axis from straight down [deg].
        start_tilt_jitter_deg: std of the random tilt added to the one that points the camera at the target
            [deg]; the target is kept in view.
        start_yaw_deg: largest start yaw about the vertical from the home orientation [deg].
        perturb: DART-style disturbance during demos, std of a slowly varying push as a fraction of full
            stick (0 = off). It is added to the applied command but not to the recorded teleop twist, so the
            arm drifts off the teacher's path and the demos show the teacher correcting it: the training
            labels cover the states a policy's own errors lead to (Laskey et al., "DART", 2017).
        perturb_tau_s: correlation time of the disturbance (an Ornstein-Uhlenbeck process) [s].
    """

    max_linear: float = 0.05
    max_angular: float = 0.25
    gain_linear: float = 2.0
    gain_angular: float = 2.5
    deadzone: float = 0.06
    noise: float = 0.04
    reaction_delay_s: float = 0.2
    stick_lag_s: float = 0.12
    goal_hold_s: float = 0.4
    demo_timeout_s: float = 45.0
    reposition_s: tuple[float, float] = (5.0, 20.0)
    move_target_probability: float = 0.5
    target_x: tuple[float, float] = (0.35, 0.58)
    target_y: tuple[float, float] = (-0.2, 0.2)
    start_offset_m: tuple[float, float] = (0.06, 0.32)
    start_offset_by_area: bool = False
    start_height_m: tuple[float, float] = (0.12, 0.45)
    start_tilt_deg: float = 30.0
    start_tilt_jitter_deg: float = 5.0
    start_yaw_deg: float = 90.0
    perturb: float = 0.0
    perturb_tau_s: float = 0.6

    def __post_init__(self) -> None:
        positive = (
            "max_linear",
            "max_angular",
            "gain_linear",
            "gain_angular",
            "goal_hold_s",
            "demo_timeout_s",
            "perturb_tau_s",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise RobotError(f"TeacherConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.deadzone < 1:
            raise RobotError(f"TeacherConfig.deadzone must be in [0, 1), got {self.deadzone}")
        if not 0 <= self.move_target_probability <= 1:  # 1: the objects move between every two demos
            raise RobotError(
                f"TeacherConfig.move_target_probability must be in [0, 1], got {self.move_target_probability}"
            )
        for name in ("noise", "reaction_delay_s", "stick_lag_s", "perturb", "start_tilt_jitter_deg"):
            if getattr(self, name) < 0:
                raise RobotError(f"TeacherConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("reposition_s", "target_x", "target_y", "start_offset_m", "start_height_m"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise RobotError(f"TeacherConfig.{name} must be (low, high), got {(lo, hi)}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for metadata, under the file format's names (`as_stored`)."""
        return as_stored(asdict(self))


@dataclass(frozen=True)
class RobotSelection:
    """Which arm a session runs on (`--robot`, `--robot-config`, `--camera`; `backends.open_robot` opens it).

    Attributes:
        robot: the backend, "sim" (MuJoCo, the default) or "ur" (a UR arm over RTDE with a wrist camera; needs
            pip install 'demotape[ur]', a robot TOML and a safety workspace; docs/hardware.md).
        robot_config: the robot TOML for "ur" (host, speed limits, the camera's TCP pose, payload, camera);
            template: robot/hardware/ur5e_example.toml.
        camera: for "ur": the wrist camera, /dev/video0 or a video file (default: the TOML's camera.source).
    """

    robot: str = "sim"
    robot_config: Path | None = None
    camera: str | None = None

    def __post_init__(self) -> None:
        if self.robot not in BACKENDS:
            raise RobotError(f"unknown robot backend {self.robot!r}; available: {', '.join(BACKENDS)}")
