"""The one control loop every session runs: observe -> command source -> t_final = t_command + t_safety ->
robot -> recorder.

`record` (the scripted teacher), `teleop` (a person's device), `deploy` (a policy, optionally with an operator
ready to take over) and every robot backend are configurations of `run_loop`; none has a loop of its own.
The loop runs on the calling thread; encoding and writing run on the TickWriter's thread. `LoopRun` is the loop
one tick at a time, for a caller that steps it itself (a Gymnasium env); `run_loop` drives one to its end.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from demotape.robot import Command, CommandSource, Event, Observation, Robot, Twist, Workspace
from demotape.robot.jpeg import jpeg_decode
from demotape.robot.types import CameraFrame

from .errors import RecorderError
from .tick import Tick, TickSink


@dataclass(frozen=True)
class LoopConfig:
    """How a session's loop runs.

    Attributes:
        max_ticks: the session ends after this many ticks (or earlier, when `until` says so).
        realtime: pace each tick to the robot's clock (a sim shown to a person; hardware paces itself).
        speed: with `realtime`, run the robot's clock this many times faster than the wall clock (a scripted
            session at a person's pace, compressed: `record --realtime --speed K`); 1 is real time.
        max_image_age_s: a tick whose newest camera frame is older than this commands zero twist and does not
            ask the source: a frozen or stalled camera must stop the arm, not let it act on an old view [s].
        intervention: record /teleop/intervention (deploy sessions, where an operator may take over).
        frames_as_recorded: the source sees each frame as the session records it: encoded here, once, at the
            session's JPEG quality and decoded (the writer records those bytes as they are); a frame the
            camera sent as JPEG already is. A deployed policy so sees what the trainer learned from (the
            recorded JPEG), not the raw render, and its session's images are exactly its inputs.
    """

    max_ticks: int
    realtime: bool = False
    speed: float = 1.0
    max_image_age_s: float = 0.2
    intervention: bool = False
    frames_as_recorded: bool = False

    def __post_init__(self) -> None:
        if self.max_ticks < 1:
            raise RecorderError(f"LoopConfig.max_ticks must be >= 1, got {self.max_ticks}")
        if not self.max_image_age_s > 0:
            raise RecorderError(f"LoopConfig.max_image_age_s must be > 0, got {self.max_image_age_s}")
        if not (self.speed > 0 and math.isfinite(self.speed)):
            raise RecorderError(f"LoopConfig.speed must be > 0, got {self.speed}")


class LoopStats(NamedTuple):
    """What a loop did.

    Attributes:
        ticks: ticks run.
        recorded_ticks: ticks with the record button on.
        stale_ticks: ticks stopped for an old camera frame.
        takeover_ticks: ticks the operator drove (deploy with takeover).
        takeovers: takeover segments started.
        wall_s: wall time of the loop [s].
        tick_s: each tick's own work (observe to handing the tick to the writer), excluding pacing [s].
        interrupted: a KeyboardInterrupt ended the loop (the file is still finished by the caller).
        stopped_by_until: `until` ended the loop.
    """

    ticks: int
    recorded_ticks: int
    stale_ticks: int
    takeover_ticks: int
    takeovers: int
    wall_s: float
    tick_s: np.ndarray
    interrupted: bool
    stopped_by_until: bool

    @property
    def loop_hz(self) -> float:
        """Ticks per wall-clock second."""
        return self.ticks / max(self.wall_s, 1e-9)


def _events(*parts: Any) -> tuple[Event, ...]:
    out: list[Event] = []
    for part in parts:
        poll = getattr(part, "poll_events", None)
        if poll is not None:
            out.extend(poll())
    return tuple(out)


class _Frames:
    """The camera frames as the source sees them: as they came or, with `LoopConfig.frames_as_recorded`, as the
    session records them (each new frame encoded once, at the session's JPEG quality, and decoded)."""

    def __init__(self, pipe: TickSink, as_recorded: bool) -> None:
        self._pipe, self._as_recorded = pipe, as_recorded
        self._last: Observation | None = None  # the last frame as recorded
        self._others: dict[str, CameraFrame] = {}  # the other cameras' last frames as recorded

    def shown(self, obs: Observation) -> Observation:
        """`obs` with its frames as the source sees them (a frame the camera sent as JPEG already is)."""
        if not self._as_recorded:
            return obs
        if obs.cameras:
            obs = replace(obs, cameras={name: self._recorded(name, f) for name, f in obs.cameras.items()})
        if obs.jpeg is not None:
            return obs
        if self._last is None or self._last.stamp_ns != obs.stamp_ns:
            jpeg = self._pipe.encode(obs.image)
            self._last = replace(obs, image=jpeg_decode(jpeg), jpeg=jpeg)
        return replace(obs, image=self._last.image, jpeg=self._last.jpeg)

    def _recorded(self, name: str, frame: CameraFrame) -> CameraFrame:
        if frame.jpeg is not None:
            return frame
        last = self._others.get(name)
        if last is None or last.stamp_ns != frame.stamp_ns:
            jpeg = self._pipe.encode(frame.image)
            last = self._others[name] = CameraFrame(frame.stamp_ns, jpeg_decode(jpeg), jpeg)
        return last


class _Pacer:
    """Sleeps after each tick until the robot's clock is due on the wall clock (`LoopConfig.realtime`), at
    `LoopConfig.speed` times the wall clock's pace."""

    def __init__(self, robot: Robot, config: LoopConfig) -> None:
        self._robot, self._realtime, self._speed = robot, config.realtime, config.speed
        self._robot_start_ns, self._wall_start_ns = robot.now_ns(), time.time_ns()

    def wait(self) -> None:
        """Sleeps until the tick just run is due (not at all without `realtime`, or when it is late)."""
        if not self._realtime:
            return
        if self._speed == 1.0:
            time.sleep(max(0.0, (self._robot.now_ns() - time.time_ns()) / 1e9))
            return
        due_ns = self._wall_start_ns + (self._robot.now_ns() - self._robot_start_ns) / self._speed
        time.sleep(max(0.0, (due_ns - time.time_ns()) / 1e9))


class _Tally:
    """The loop's counts (`LoopStats`), tick by tick."""

    def __init__(self) -> None:
        self.ticks = self.recorded = self.stale = self.taken = self.takeovers = 0
        self._was_taken = False

    def add(self, command: Command, stale: bool) -> None:
        """Counts one tick that ran `command` (`stale`: stopped for an old camera frame)."""
        self.ticks += 1
        self.recorded += command.recording
        self.stale += stale
        self.taken += command.takeover
        self.takeovers += command.takeover and not self._was_taken
        self._was_taken = command.takeover

    def stats(self, wall_s: float, tick_s: np.ndarray, interrupted: bool, stopped: bool) -> LoopStats:
        """The counts as `LoopStats`."""
        counts = (self.ticks, self.recorded, self.stale, self.taken, self.takeovers)
        return LoopStats(*counts, wall_s, tick_s[: self.ticks], interrupted, stopped)


def _stopped(last: Command) -> Command:
    """A stale tick's command after `last`: zero twist with `last`'s record button, and where a policy ran, a
    zero policy twist (a policy session keeps its /policy/twist series whole while the arm is stopped)."""
    return Command(recording=last.recording, policy=None if last.policy is None else Twist())


def _apply(
    robot: Robot, workspace: Workspace, obs: Observation, command: Command, retreat: Twist | None
) -> tuple[Twist, Twist]:
    """A tick on a fresh frame: the safety twist, and the twist the robot applied for the source's command (a
    non-finite drive is applied as zero twist; the safety twist always). While the wrist wrench is over the
    workspace's force limit (`retreat`: `_retreat`), the safety twist holds the retreat and is applied alone:
    the drive is left out."""
    safety = workspace.safety_twist(obs.ee_pose)
    if retreat is not None:
        safety = safety + retreat
        return safety, robot.command(safety)
    drive = command.drive()
    return safety, robot.command((drive if drive.is_finite() else Twist()) + safety)


def _retreat(workspace: Workspace, obs: Observation) -> Twist | None:
    """The force limit's retreat for this tick's wrench samples, None without a limit or within it."""
    return None if workspace.force is None else workspace.force.retreat(obs.wrench)


class _Sensors:
    """What a tick records of the sensors beyond the wrist camera: the other cameras' new frames, the gripper's
    command (held from the last command that set it; 0, open, until one does) and the force limit's events
    (one when a retreat starts, naming the wrench)."""

    def __init__(self, workspace: Workspace) -> None:
        self._force = workspace.force
        self._stamps: dict[str, int] = {}
        self._gripper = 0.0
        self._retreating = False

    def new_frames(self, obs: Observation) -> dict[str, CameraFrame]:
        """The other cameras' frames whose stamps changed since the last tick."""
        new = {n: f for n, f in obs.cameras.items() if self._stamps.get(n) != f.stamp_ns}
        self._stamps.update({n: f.stamp_ns for n, f in new.items()})
        return new

    def gripper(self, robot: Robot, obs: Observation, command: Command, stale: bool) -> float | None:
        """The gripper's command this tick, handed to the robot (`grip`); None on an arm without a gripper."""
        if obs.gripper is None:
            return None
        if command.gripper is not None and not stale and math.isfinite(command.gripper):
            self._gripper = min(1.0, max(0.0, float(command.gripper)))
            grip = getattr(robot, "grip", None)
            if grip is not None:
                grip(self._gripper)
        return self._gripper

    def events(self, obs: Observation, retreat: Twist | None) -> tuple[Event, ...]:
        """A `force_limit` event where a retreat (`_retreat`'s, this tick) starts."""
        if self._force is None:
            return ()
        over = retreat is not None
        started, self._retreating = over and not self._retreating, over
        if not started:
            return ()
        worst = max(obs.wrench, key=lambda s: self._force.over(s.wrench) if self._force else 0.0).wrench
        f, t = float(np.linalg.norm(worst.force)), float(np.linalg.norm(worst.torque))
        limit = f"{self._force.max_force:g} N, {self._force.max_torque:g} N m"
        return (Event("force_limit", f"wrench {f:.1f} N, {t:.2f} N m over the limit ({limit}): retreating"),)


class _Ticker:
    """One tick of the loop: capture -> source (or, on an old frame, zero twist) -> safety -> robot -> writer.

    See `run_loop` for the arguments.
    """

    def __init__(
        self,
        robot: Robot,
        source: CommandSource,
        workspace: Workspace,
        pipe: TickSink,
        config: LoopConfig,
        target: Callable[[], tuple[float, ...]] | None,
        scene: Callable[[], str | None] | None,
    ) -> None:
        self._robot, self._source, self._workspace, self._pipe = robot, source, workspace, pipe
        self._target, self._scene, self._intervention = target, scene, config.intervention
        self._max_age_ns = round(config.max_image_age_s * 1e9)
        self._frames = _Frames(pipe, config.frames_as_recorded)
        # Until the source has acted, a stale tick guesses whether a policy runs from the session kind: deploy
        # sessions (intervention) record /policy/twist, others have no such channel (a real camera's first
        # frame may already be stale).
        self._last = Command(policy=Twist() if config.intervention else None)
        self._last_frame_ns: int | None = None
        self._sensors = _Sensors(workspace)

    def capture(self) -> _Seen:
        """The next tick's capture: the robot observed once, its frames as the source sees them, the target and
        scene as imaged (before anything acts) and whether the frame is stale (older than `max_image_age_s`)."""
        robot = self._robot
        obs = self._frames.shown(robot.observe())
        now = robot.now_ns()
        target_now = self._target() if self._target is not None else None
        scene_now = self._scene() if self._scene is not None else None
        return _Seen(obs, now, target_now, scene_now, now - obs.stamp_ns > self._max_age_ns)

    def run(self, seen: _Seen) -> tuple[Command, bool]:
        """Runs the captured tick and hands it to the writer; returns the command run and whether the tick was
        stale (zero twist, the source not asked)."""
        robot, obs, stale = self._robot, seen.obs, seen.stale
        sensors = self._sensors
        command = _stopped(self._last) if stale else self._source.act(obs)
        gripper = sensors.gripper(robot, obs, command, stale)  # before the arm moves: both act this period
        retreat = _retreat(self._workspace, obs)
        if stale:  # an old frame stops the arm, but the force limit still backs it off
            safety = retreat or Twist()
            applied = robot.command(safety)
        else:
            safety, applied = _apply(robot, self._workspace, obs, command, retreat)
        self._last = command
        new_frame = obs.stamp_ns != self._last_frame_ns  # a frame is recorded once, when it arrives
        self._last_frame_ns = obs.stamp_ns
        self._pipe.put(
            Tick(
                seen.now_ns,
                obs.image if new_frame else None,
                obs.ee_pose,
                obs.joints,
                command.teleop,
                safety,
                applied,
                command.recording,
                seen.target,
                policy=command.policy,
                image_stamp=obs.stamp_ns,
                intervention=command.takeover if self._intervention else None,
                events=_events(self._source, robot) + sensors.events(obs, retreat),
                jpeg=obs.jpeg if new_frame else None,
                scene=seen.scene,
                wrench=obs.wrench,
                cameras=sensors.new_frames(obs),
                gripper_command=gripper,
                gripper_opening=obs.gripper,
            )
        )
        return command, stale


class _Seen(NamedTuple):
    """One tick's capture (`_Ticker.capture`): the observation as the source sees it, the tick's stamp [ns],
    the target and scene as imaged, and whether the frame is stale."""

    obs: Observation
    now_ns: int
    target: tuple[float, ...] | None
    scene: str | None
    stale: bool


class LoopRun:
    """The control loop's ticks one at a time: `capture` the next tick's observation, then `tick` runs it
    (source, safety, robot, writer) and says whether the loop is over (`until`, or `max_ticks`).

    `run_loop` drives one to the end; a caller that steps the loop itself (lab/gym: a Gymnasium env, whose
    `step` is handed the action for the observation it returned last) drives its own, so its ticks are the
    same ticks. See `run_loop` for the arguments.
    """

    def __init__(
        self,
        robot: Robot,
        source: CommandSource,
        workspace: Workspace,
        pipe: TickSink,
        config: LoopConfig,
        *,
        target: Callable[[], tuple[float, ...]] | None = None,
        until: Callable[[Observation, Command], bool] | None = None,
        scene: Callable[[], str | None] | None = None,
    ) -> None:
        self.config = config
        self._ticker = _Ticker(robot, source, workspace, pipe, config, target, scene)
        self._tally, self._until = _Tally(), until
        self._tick_s = np.zeros(config.max_ticks)
        self._seen: _Seen | None = None
        self._capture_s = 0.0
        self.stopped_by_until = False
        self._start = time.perf_counter()

    @property
    def ticks(self) -> int:
        """Ticks run."""
        return self._tally.ticks

    @property
    def over(self) -> bool:
        """True once `until` ended the loop or it ran `max_ticks`."""
        return self.stopped_by_until or self._tally.ticks >= self.config.max_ticks

    def capture(self) -> Observation:
        """Observes the next tick (once per tick): what the source will be shown."""
        t0 = time.perf_counter()
        self._seen = self._ticker.capture()
        self._capture_s = time.perf_counter() - t0
        return self._seen.obs

    def tick(self) -> bool:
        """Runs the captured tick; True when the loop is over.

        Raises:
            RecorderError: no tick captured, or the loop is over.
        """
        if self._seen is None or self.over:
            raise RecorderError("LoopRun.tick: " + ("the loop is over" if self.over else "capture() the tick first"))
        t0 = time.perf_counter()
        seen, self._seen = self._seen, None
        command, stale = self._ticker.run(seen)
        self._tally.add(command, stale)
        self._tick_s[self._tally.ticks - 1] = self._capture_s + time.perf_counter() - t0
        if self._until is not None and self._until(seen.obs, command):
            self.stopped_by_until = True
        return self.over

    def stats(self, interrupted: bool = False) -> LoopStats:
        """What the loop did so far (`interrupted`: a KeyboardInterrupt, or a caller that gave up on it)."""
        return self._tally.stats(time.perf_counter() - self._start, self._tick_s, interrupted, self.stopped_by_until)


def run_loop(
    robot: Robot,
    source: CommandSource,
    workspace: Workspace,
    pipe: TickSink,
    config: LoopConfig,
    *,
    target: Callable[[], tuple[float, ...]] | None = None,
    until: Callable[[Observation, Command], bool] | None = None,
    progress: Callable[[int, int], None] | None = None,
    scene: Callable[[], str | None] | None = None,
) -> LoopStats:
    """Runs ticks until `config.max_ticks`, `until(obs, command)` is true, or Ctrl-C.

    Args:
        robot: any `Robot` backend.
        source: what commands the arm; `poll_events()` on the source or the robot, where present, is asked
            once a tick and its events recorded on /events.
        workspace: the safety workspace; its twist is added to every command.
        pipe: the session's writer thread.
        config: tick count, pacing, stale-frame rule.
        cup: the cup position as imaged (sim only: the teacher's privileged view, recorded on /world/cup_pose).
        until: asked after each tick; True ends the session (a deploy trial held at the goal).
        progress: called as progress(ticks_done, max_ticks) every 30 ticks.
        scene: the scene as imaged, JSON (a varied sim scene: recorded on /scene at each change).
    """
    run = LoopRun(robot, source, workspace, pipe, config, target=target, until=until, scene=scene)
    return drive(run, robot, progress)


def drive(run: LoopRun, robot: Robot, progress: Callable[[int, int], None] | None = None) -> LoopStats:
    """Runs `run`'s ticks to its end (or Ctrl-C), paced as its config says; its stats then."""
    config = run.config
    pacer = _Pacer(robot, config)
    interrupted = False
    try:
        while not run.over:
            run.capture()
            run.tick()
            pacer.wait()
            if progress is not None and (run.ticks % 30 == 0 or run.ticks == config.max_ticks):
                progress(run.ticks, config.max_ticks)
    except KeyboardInterrupt:
        interrupted = True
    return run.stats(interrupted)
