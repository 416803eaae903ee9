"""Stage changes of a staged task (`[[stage]]`, docs/tasks.md) as session events: each demo's stages tracked on
the sim's privileged world state, its stage starts, ends and where it stopped recorded on /events
(docs/format.md, "Events")."""

from __future__ import annotations

from collections.abc import Callable

from demotape.robot import Command, CommandSource, Event, Observation
from demotape.robot.task.spec import Task
from demotape.robot.task.world import StageTracker, WorldState


class StageEvents:
    """A command source that passes `source`'s commands through and tracks each demo's stages.

    A demo is a run of ticks with the record button on; at its first tick a new `StageTracker` starts. Events
    (`poll_events`, asked once a tick by the loop): `stage_start` (message: the stage's name), `stage_done`
    ("NAME in S s": how long it took on the session clock) and, where a demo ends before its last stage or
    passes a stage's time limit, `stage_stopped` (the name of the stage it stopped at).

    Args:
        source: the session's command source (the scripted teacher's, a person's device).
        task: the staged task.
        world: the world's state now (`SimRobot.world_state`).
        rate_hz: the control rate [Hz].
    """

    def __init__(self, source: CommandSource, task: Task, world: Callable[[], WorldState], rate_hz: float) -> None:
        self._source, self._task, self._world, self._rate = source, task, world, rate_hz
        self._tracker: StageTracker | None = None
        self._announced = 0  # the stages of this demo whose start was said
        self._events: list[Event] = []

    def act(self, obs: Observation) -> Command:
        """The source's command; the demo's stages updated with the world as imaged."""
        command = self._source.act(obs)
        if command.recording:
            self._track(obs.stamp_ns)
        elif self._tracker is not None:  # the demo ended
            self._stop()
        return command

    def poll_events(self) -> list[Event]:
        """The stage events since the last call, and the source's own."""
        poll = getattr(self._source, "poll_events", None)
        out, self._events = [*(poll() if poll is not None else ()), *self._events], []
        return out

    def _track(self, stamp_ns: int) -> None:
        if self._tracker is None:
            self._tracker, self._announced = StageTracker(self._task, self._rate), 0
        tracker = self._tracker
        if tracker.done or tracker.failed:
            return
        before = tracker.current
        tracker.update(stamp_ns, self._world())
        for k in range(before, tracker.current):  # the stages that ended this tick, in order
            self._announce(k)
            record = tracker.records[k]
            seconds = ((record.end_ns or 0) - (record.start_ns or 0)) / 1e9
            self._say("stage_done", f"{record.name} in {seconds:.3f} s")
        if not tracker.done:
            self._announce(tracker.current)
        if tracker.failed:  # over a stage's time limit: said now, the rest of the demo not tracked
            self._say("stage_stopped", tracker.stages[tracker.current].name)

    def _announce(self, k: int) -> None:
        """A `stage_start` for stage k, once."""
        assert self._tracker is not None
        if k >= self._announced:
            self._say("stage_start", self._tracker.stages[k].name)
            self._announced = k + 1

    def _stop(self) -> None:
        """The demo ended: where it stopped, if it did not finish (and was not stopped by a time limit)."""
        tracker, self._tracker = self._tracker, None
        if tracker is not None and not tracker.done and not tracker.failed:
            self._say("stage_stopped", tracker.stages[tracker.current].name)

    def _say(self, kind: str, message: str) -> None:
        self._events.append(Event(kind, message))
