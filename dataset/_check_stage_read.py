"""What `check` reads of a staged task's session (`[[stage]]`, docs/tasks.md): each demo's stage events on /events
(`recorder.stage_events`: `stage_start` "NAME", `stage_done` "NAME in S s", `stage_stopped` "NAME"; docs/format.md,
"Events").

The events are the record: `record` judged the stages with the one goal test on the sim's privileged world state,
which a session does not store, so `check` does not judge them again. A demo's events are those stamped from its
start to its end inclusive: the `stage_stopped` of a demo that ends before its last stage is stamped at the tick
the button went off, the demo's end.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from demotape.recorder import SessionRead, topics
from demotape.recorder.edits import DemoEdits
from demotape.robot.task.stages import Stage

from .task import SPEC_KEY, session_task

STAGE_KINDS = ("stage_start", "stage_done", "stage_stopped")
_DONE = re.compile(r"(?P<name>.+) in (?P<seconds>[0-9]+(?:\.[0-9]*)?) s")


class DemoStages(NamedTuple):
    """One demo's stages as its events say.

    Attributes:
        demo: the demo's number (as recorded).
        dropped: the session's edits drop it (the scripted teacher's discards are drops).
        events: how many stage events it has (0: its stages are not recorded).
        done: (stage, seconds it took [s]; None where the message does not say) per `stage_done`, in order.
        stopped_at: the first stage it did not finish (None: it finished every stage).
        out_of_time: its `stage_stopped` came before the demo's end: the stage passed its time limit.
    """

    demo: int
    dropped: bool
    events: int
    done: tuple[tuple[str, float | None], ...]
    stopped_at: str | None
    out_of_time: bool = False

    @property
    def finished(self) -> bool:
        """It has stage events and stopped at none: every stage done, in order."""
        return self.events > 0 and self.stopped_at is None


class StageTrack(NamedTuple):
    """A staged session's stages as `check` reads them.

    Attributes:
        stages: the task's stages, in order.
        demos: one entry per demo as recorded, dropped ones included.
    """

    stages: tuple[Stage, ...]
    demos: tuple[DemoStages, ...]

    @property
    def recorded(self) -> bool:
        """Some demo has stage events (a session of a recorder that tracks stages)."""
        return any(d.events for d in self.demos)


def _events(rec: SessionRead) -> list[tuple[int, str, str]]:
    """The session's stage events as (stamp [ns], kind, message); other kinds and unreadable payloads skipped."""
    read = rec.topics.get(topics.EVENTS.name)
    if read is None:
        return []
    out = []
    for stamp, payload in zip(read.stamps.tolist(), read.payloads, strict=True):
        try:
            event = json.loads(payload) if isinstance(payload, str) else None
        except ValueError:
            continue
        if isinstance(event, dict) and event.get("kind") in STAGE_KINDS:
            out.append((int(stamp), str(event["kind"]), str(event.get("message", ""))))
    return out


def _demo_stages(
    demo: int, stages: tuple[Stage, ...], events: Sequence[tuple[int, str, str]], end_ns: int, dropped: bool
) -> DemoStages:
    """One demo's stages from its events (in stamp order)."""
    done: list[tuple[str, float | None]] = []
    stopped: tuple[int, str] | None = None
    for stamp, kind, message in events:
        if kind == "stage_done":
            match = _DONE.fullmatch(message)
            done.append((match["name"], float(match["seconds"])) if match else (message, None))
        elif kind == "stage_stopped" and stopped is None:
            stopped = (stamp, message)
    names = [s.name for s in stages]
    finished = [name for name, _ in done] == names
    stopped_at = None
    if events and not finished:
        stopped_at = stopped[1] if stopped is not None else names[min(len(done), len(names) - 1)]
    out_of_time = stopped is not None and stopped[0] < end_ns
    return DemoStages(demo, dropped, len(events), tuple(done), stopped_at, out_of_time)


def read_stage_track(
    rec: SessionRead, metadata: Mapping[str, Any], recorded: Sequence[tuple[int, int]], edits: DemoEdits, where: str
) -> StageTrack | None:
    """A session's stages per demo, or None where its task has no `[[stage]]`s (or it carries no task spec).

    Args:
        rec: the session as read (with /events).
        metadata: its `demotape.session` metadata.
        recorded: every demo's [start, end) as recorded [ns].
        edits: the session's edits (which demos are dropped).
        where: the file, for messages.

    Raises:
        DatasetError: a stored task spec that does not read.
    """
    if SPEC_KEY not in metadata:
        return None
    stages = session_task(metadata, where).stages
    if not stages:
        return None
    events = _events(rec)
    demos = tuple(
        _demo_stages(k, stages, [e for e in events if start <= e[0] <= end], end, k in edits.dropped)
        for k, (start, end) in enumerate(recorded)
    )
    return StageTrack(stages, demos)
