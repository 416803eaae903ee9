"""Recording a scripted-teacher teleop session in the sim: one session, one MCAP file.

The session runs the shared control loop (`loop.run_loop`) with the teacher as its command source, in a file
assembled by `plan.SessionPlan` as every session's is; encoding and writing run on the TickWriter's thread.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from demotape.robot import Command, Observation, Phase, ScriptedTeacher, SimConfig, SimRobot, TeacherSource, load_task

from .config import RecordConfig
from .discard import DiscardingSource, KeyPresses
from .loop import LoopConfig, LoopStats
from .plan import SessionPlan, task_workspace
from .session_run import SessionOutcome
from .stage_events import StageEvents
from .tick import TickObserver


class RecordResult(NamedTuple):
    """What a recording produced."""

    path: Path
    frames: int
    demos: int
    recorded_s: float
    duration_s: float
    interrupted: bool
    discarded: tuple[int, ...] = ()  # demos dropped with the discard key (in the edits sidecar)
    loop: LoopStats | None = None  # what the loop did: tick times, stale ticks, wall time
    finishing_s: float = 0.0  # past --minutes, to finish the demo in progress then [s of session clock]


def record_session(
    config: RecordConfig,
    progress: Callable[[int, int], None] | None = None,
    keys: KeyPresses | None = None,
    observer: TickObserver | None = None,
    opened: Callable[[Path], None] | None = None,
) -> RecordResult:
    """Records one scripted-teacher teleop session in the sim.

    Args:
        config: what to record.
        progress: called as progress(ticks_done, ticks_total) every few ticks.
        keys: a terminal's discard keys (a person watching drops the latest demo), or None.
        observer: called on the writer thread with each tick (a live view, a learner's demo clock).
        opened: told the growing file's path (`NAME.mcap.part`) before the first tick.

    Returns:
        The file written and its counts. A KeyboardInterrupt ends the session early: what was captured is
        still finished into a complete file, and `interrupted` is True.

    Raises:
        RecorderError: the output cannot be written.
        RobotError: a bad workspace file or sim setting.
    """
    task = load_task(config.task)
    workspace = task_workspace(task, config.workspace)
    plan = SessionPlan.new(config.out_dir, "teleop")
    sim_config = SimConfig(camera_width=config.camera_size, camera_height=config.camera_size)
    ticks_total = round(config.minutes * 60.0 * sim_config.rate_hz)
    with SimRobot(sim_config, start_ns=time.time_ns(), task=task) as sim:
        teacher = ScriptedTeacher(sim, workspace, task.goal, task.teacher_config(config.teacher), seed=config.seed)
        plan = plan.for_sim(sim, workspace, config.seed).with_metadata(
            teacher=json.dumps(teacher.config.to_dict()), record_config=json.dumps(config.to_dict())
        )
        source = DiscardingSource(TeacherSource(teacher), plan.path, plan.session_id, keys)
        ending = _DemoInProgress(teacher, ticks_total)
        ticks_most = ticks_total + ending.grace_ticks(sim_config.rate_hz)
        # a staged task's demos have their stage changes on /events (recorder/stage_events.py)
        driver = StageEvents(source, task, sim.world_state, sim_config.rate_hz) if task.stages else source
        done = plan.run(
            sim,
            driver,
            workspace,
            LoopConfig(ticks_most, realtime=config.realtime, speed=config.speed),
            compression=config.compression,
            jpeg_quality=config.jpeg_quality,
            until=ending.done,
            progress=None if progress is None else lambda n, _: progress(min(n, ticks_total), ticks_total),
            summary=lambda _: {"demos": str(teacher.demos_started), "demos_reached_goal": str(teacher.demos_succeeded)},
            observer=observer,
            opened=opened,
        )
    if progress is not None:
        progress(ticks_total, ticks_total)
    return _result(done, teacher, tuple(source.discarded), ticks_total, sim_config.rate_hz)


class _DemoInProgress:
    """When a scripted recording ends: at its length, or, when a demo is in progress then, once that demo ends
    (the goal held, or the teacher's demo timeout), so a fresh recording never stops inside a demo that `check`
    would report as not reaching the goal."""

    def __init__(self, teacher: ScriptedTeacher, ticks: int) -> None:
        self.teacher, self.ticks, self.ticked = teacher, ticks, 0

    def grace_ticks(self, rate_hz: float) -> int:
        """The most ticks a demo in progress can still take: the teacher gives up on one at its demo timeout."""
        return math.ceil(self.teacher.config.demo_timeout_s * rate_hz) + 1

    def done(self, obs: Observation, command: Command) -> bool:
        """Asked after each tick."""
        self.ticked += 1
        return self.ticked >= self.ticks and self.teacher.phase is Phase.REPOSITION


def _result(
    done: SessionOutcome, teacher: ScriptedTeacher, discarded: tuple[int, ...], ticks: int, rate: float
) -> RecordResult:
    """What the recording produced, its times in seconds of the sim's clock at `rate` [Hz]."""
    return RecordResult(
        done.path,
        done.frames,
        teacher.demos_started,
        done.stats.recorded_ticks / rate,
        done.frames / rate,
        done.stats.interrupted,
        discarded,
        done.stats,
        max(0, done.stats.ticks - ticks) / rate,
    )
