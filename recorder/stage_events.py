"""Stage changes of a staged task (`[[stage]]`, docs/tasks.md) as session events: each demo's stages tracked on
the sim's privileged world state, its stage starts, ends and where it stopped recorded on /events
(docs/format.md, "Events")."""

from __future__ import annotations

from collections.abc import Callable

from demotape.robot import Command, CommandSource, Event, Observation
from demotape.robot.task.spec import Task
from demotape.robot.task.world import StageTracker, WorldState


class StageAnnouncer:
    """What a stream of `StageTracker` updates says on /events: `stage_start` (message: the stage's name),
    `stage_done` ("NAME in S s": how long it took on the session clock) and `stage_stopped` (the name of the
    stage a demo or trial stopped at: past its time limit, or ended before its last stage), for one run (a
    demo, a deploy trial) after another (`begin`); `take` hands the events said since the last call."""

    def __init__(self) -> None:
        self._announced = 0  # the stages whose start was said
        self._events: list[Event] = []

    def begin(self) -> None:
        """A new run (a demo) starts: its stages are announced from the first."""
        self._announced = 0

    def updated(self, tracker: StageTracker, before: int) -> None:
        """After `tracker.update`: the stages that ended on it (from stage `before` on), in order, the start of
        the one now current, and a `stage_stopped` where a stage went past its time limit."""
        for k in range(before, tracker.current):
            self._announce(tracker, k)
            record = tracker.records[k]
            seconds = ((record.end_ns or 0) - (record.start_ns or 0)) / 1e9
            self._say("stage_done", f"{record.name} in {seconds:.3f} s")
        if not tracker.done:
            self._announce(tracker, tracker.current)
        if tracker.failed:  # over a stage's time limit: said now, the rest not tracked
            self._say("stage_stopped", tracker.stages[tracker.current].name)

    def stopped(self, tracker: StageTracker) -> None:
        """The run ended: where it stopped, if it did not finish (and was not stopped by a time limit)."""
        if not tracker.done and not tracker.failed:
            self._say("stage_stopped", tracker.stages[tracker.current].name)

    def take(self) -> list[Event]:
        """The events said since the last call."""
        out, self._events = self._events, []
        return out

    def _announce(self, tracker: StageTracker, k: int) -> None:
        if k >= self._announced:
            self._say("stage_start", tracker.stages[k].name)
            self._announced = k + 1

    def _say(self, kind: str, message: str) -> None:
        self._events.append(Event(kind, message))


class StageEvents:
    """A command source that passes `source`'s commands through and tracks each demo's stages.

    A demo is a run of ticks with the record button on; at its first tick a new `StageTracker` starts. Its
    events (`poll_events`, asked once a tick by the loop) are `StageAnnouncer`'s: `stage_start`, `stage_done`
    and, where a demo ends before its last stage or passes a stage's time limit, `stage_stopped`.

    Args:
        source: the session's command source (the scripted teacher's, a person's device).
        task: the staged task.
        world: the world's state now (`SimRobot.world_state`).
        rate_hz: the control rate [Hz].
    """

    def __init__(self, source: CommandSource, task: Task, world: Callable[[], WorldState], rate_hz: float) -> None:
        self._source, self._task, self._world, self._rate = source, task, world, rate_hz
        self._tracker: StageTracker | None = None
        self._announcer = StageAnnouncer()

    def act(self, obs: Observation) -> Command:
        """The source's command; the demo's stages updated with the world as imaged."""
        command = self._source.act(obs)
        if command.recording:
            self._track(obs.stamp_ns)
        elif self._tracker is not None:  # the demo ended
            tracker, self._tracker = self._tracker, None
            self._announcer.stopped(tracker)
        return command

    def poll_events(self) -> list[Event]:
        """The stage events since the last call, and the source's own."""
        poll = getattr(self._source, "poll_events", None)
        return [*(poll() if poll is not None else ()), *self._announcer.take()]

    def _track(self, stamp_ns: int) -> None:
        if self._tracker is None:
            self._tracker = StageTracker(self._task, self._rate)
            self._announcer.begin()
        tracker = self._tracker
        if tracker.done or tracker.failed:
            return
        before = tracker.current
        tracker.update(stamp_ns, self._world())
        self._announcer.updated(tracker, before)
