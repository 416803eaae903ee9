"""`demotape teleop`: a person at the controls (gamepad or SpaceMouse), one session, one MCAP file.

The same world, safety workspace, 30 Hz loop and file contract as `record`; the command source is the
person's device through its mapping, and the session's metadata names the device and the mapping. The sim
runs in real time (a person is watching); a real backend paces itself.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from demotape.robot import Robot, SimConfig, SimRobot, load_task
from demotape.robot.devices import DeviceSource, InputDevice, load_mapping, open_device

from .config import MAX_MINUTES, TeleopConfig
from .discard import DiscardingSource, KeyPresses
from .loop import LoopConfig, LoopStats
from .monitor import CameraMonitor, chain
from .plan import SessionPlan, task_workspace
from .session_run import SessionOutcome
from .tick import TickObserver


class TeleopResult(NamedTuple):
    """What a teleop session produced."""

    path: Path
    frames: int
    demos: int
    recorded_s: float
    duration_s: float
    interrupted: bool
    stats: LoopStats
    discarded: tuple[int, ...] = ()  # demos dropped with the discard button or key (in the edits sidecar)
    warnings: tuple[tuple[int, str], ...] = ()  # the live camera warnings given: (tick stamp [ns], line)


def _loop(config: TeleopConfig, rate_hz: float, realtime: bool) -> LoopConfig:
    """`config.minutes` of ticks at `rate_hz` [Hz] (None: up to `MAX_MINUTES`), paced in real time if asked."""
    minutes = config.minutes if config.minutes is not None else MAX_MINUTES
    return LoopConfig(round(minutes * 60.0 * rate_hz), realtime=realtime)


def _result(
    done: SessionOutcome, source: DeviceSource, discarding: DiscardingSource, monitor: CameraMonitor | None, rate: float
) -> TeleopResult:
    """What the session produced, its times in seconds of its robot's clock at `rate` [Hz]."""
    stats = done.stats
    return TeleopResult(
        done.path,
        done.frames,
        source.demos_started,
        stats.recorded_ticks / rate,
        stats.ticks / rate,
        stats.interrupted,
        stats,
        tuple(discarding.discarded),
        tuple(monitor.warnings) if monitor is not None else (),
    )


def teleop_session(
    config: TeleopConfig,
    device: InputDevice | None = None,
    robot: Robot | None = None,
    observer: TickObserver | None = None,
    progress: Callable[[int, int], None] | None = None,
    keys: KeyPresses | None = None,
    warn: Callable[[str], None] | None = None,
    opened: Callable[[Path], None] | None = None,
) -> TeleopResult:
    """Records one teleop session driven by a person's device.

    Args:
        config: what to record.
        device: the device (None: open `config.device` / `config.device_name`).
        robot: the backend (None: the sim, which this function also closes).
        observer: a live view, called on the writer thread with each tick (see TickWriter).
        opened: told the growing file's path (`NAME.mcap.part`) before the first tick (a learner beside it).
        progress: called as progress(ticks_done, ticks_total) every 30 ticks.
        keys: the terminal's discard keys (besides the mapping's discard button), or None.
        warn: receives the live camera warnings (rate below the configured one, frozen frames), or None.

    Raises:
        RecorderError / RobotError: a bad mapping, a missing device, an unwritable output.
    """
    mapping = load_mapping(config.device, config.mapping)
    task = load_task(config.task)
    workspace = task_workspace(task, config.workspace)
    plan = SessionPlan.new(config.out_dir, "teleop")
    device = device or open_device(config.device, config.device_name)
    source = DeviceSource(device, mapping, discard=True)
    sim = None
    if robot is None:  # the sim, which this function also closes
        sim = SimRobot(SimConfig(config.camera_size, config.camera_size), start_ns=time.time_ns(), task=task)
    bot: Robot = sim if sim is not None else robot
    loop = _loop(config, bot.rate_hz, config.realtime and sim is not None)
    monitor = CameraMonitor(bot.rate_hz, warn) if warn is not None else None
    try:
        # On the sim, a varied task shows a person its nominal scene (recorded on /scene).
        plan = plan.for_sim(sim, workspace) if sim is not None else plan.for_robot(bot, workspace, task)
        operator = {"device": config.device, "name": device.name, "mapping": mapping.to_dict()}
        plan = plan.with_metadata(operator=json.dumps(operator), teleop_config=json.dumps(config.to_dict()))
        discarding = DiscardingSource(source, plan.path, plan.session_id, keys)
        done = plan.run(
            bot,
            discarding,
            workspace,
            loop,
            jpeg_quality=config.jpeg_quality,
            observer=chain(monitor, observer),
            progress=progress,
            summary=lambda _: {"demos": str(source.demos_started)},
            opened=opened,
        )
    finally:
        source.close()
        if sim is not None:
            sim.close()
    return _result(done, source, discarding, monitor, bot.rate_hz)
