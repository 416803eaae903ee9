"""`demotape teleop`: a person at the controls (gamepad or SpaceMouse), one session, one MCAP file.

The same world, safety workspace, 30 Hz loop and file contract as `record`; the command source is the
person's device through its mapping, and the session's metadata names the device and the mapping. The sim
runs in real time (a person is watching); a real backend paces itself.
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

from demotape.robot import Robot, SimConfig, SimRobot, load_task
from demotape.robot.devices import DeviceSource, InputDevice, load_mapping, open_device

from .config import MAX_MINUTES, TeleopConfig
from .discard import DiscardingSource, KeyPresses
from .errors import RecorderError
from .loop import LoopConfig, LoopStats, run_session
from .monitor import CameraMonitor, chain
from .session import (
    SESSION_METADATA,
    robot_session_metadata,
    scene_json,
    session_filename,
    sim_cup,
    sim_session_metadata,
    task_workspace,
)
from .tick import TickObserver
from .topics import SCENE, SIM_TELEOP_TOPICS, TELEOP_TOPICS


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
    try:
        config.out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecorderError(f"cannot create output directory {config.out_dir}: {err.strerror}") from None
    device = device or open_device(config.device, config.device_name)
    source = DeviceSource(device, mapping, discard=True)
    own_robot = robot is None
    sim = (
        SimRobot(SimConfig(config.camera_size, config.camera_size), start_ns=time.time_ns(), task=task)
        if own_robot
        else None
    )
    bot: Robot = sim if sim is not None else robot
    started = datetime.now(UTC)
    session_id = uuid.uuid4().hex
    path = config.out_dir / session_filename("teleop", started, session_id)
    operator = {"device": config.device, "name": device.name, "mapping": mapping.to_dict()}
    minutes = config.minutes if config.minutes is not None else MAX_MINUTES
    loop = LoopConfig(round(minutes * 60.0 * bot.rate_hz), realtime=config.realtime and sim is not None)
    discarding = DiscardingSource(source, path, session_id, keys)
    monitor = CameraMonitor(bot.rate_hz, warn) if warn is not None else None
    scene = None
    try:
        if sim is not None:
            meta = sim_session_metadata("teleop", sim, session_id, started, 0, workspace, task.goal)
            attachments = [("world.xml", "application/xml", sim.mjcf.encode())]
            topics, cup = SIM_TELEOP_TOPICS, (lambda: sim_cup(sim))
            if sim.scene is not None:  # a varied task: a person sees its nominal scene, recorded on /scene
                topics, scene = (*topics, SCENE), scene_json(lambda: sim.scene)
        else:
            meta = robot_session_metadata("teleop", bot, session_id, started, workspace, task)
            attachments, topics, cup = [], TELEOP_TOPICS, None
        meta.update(operator=json.dumps(operator), teleop_config=json.dumps(config.to_dict()))
        done = run_session(
            bot,
            discarding,
            workspace,
            path,
            topics,
            {SESSION_METADATA: meta},
            loop,
            attachments=attachments,
            jpeg_quality=config.jpeg_quality,
            observer=chain(monitor, observer),
            cup=cup,
            progress=progress,
            summary=lambda _: {"demos": str(source.demos_started)},
            scene=scene,
            opened=opened,
        )
    finally:
        source.close()
        if sim is not None:
            sim.close()
    rate = bot.rate_hz
    return TeleopResult(
        path,
        done.frames,
        source.demos_started,
        done.stats.recorded_ticks / rate,
        done.stats.ticks / rate,
        done.stats.interrupted,
        done.stats,
        tuple(discarding.discarded),
        tuple(monitor.warnings) if monitor is not None else (),
    )
