"""One session file around one control loop: `run_session` records a loop to its end; `SessionRun` holds the
file open around a `LoopRun` that its caller steps (lab/gym: a Gymnasium env's episode), then finishes it the
same way, so both write the same file.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Literal, NamedTuple

from demotape.robot import Command, CommandSource, Observation, Robot, Workspace

from .errors import RecorderError
from .loop import LoopConfig, LoopRun, LoopStats, drive
from .tick import TickObserver, TickWriter
from .topics import DEFAULT_JPEG_QUALITY, IMAGE, SUMMARY_METADATA, TopicSpec
from .writer import SessionWriter


class SessionOutcome(NamedTuple):
    """A finished session file and what its loop did."""

    path: Path
    frames: int
    stats: LoopStats


class SessionRun:
    """A session file open around one `LoopRun` (`loop`, from entering to `finish`): the writer opened, the
    writer thread started, the summary record written and the file closed at `finish`.

    Leaving it unfinished (an exception, or a caller that gave up on the loop) still leaves a complete file: an
    exception propagates after the file is closed with what was captured; a quiet exit finishes it as
    interrupted. See `run_session` for the arguments.
    """

    def __init__(
        self,
        robot: Robot,
        source: CommandSource,
        workspace: Workspace,
        path: Path,
        topics: Iterable[TopicSpec],
        metadata: Mapping[str, Mapping[str, str]],
        loop: LoopConfig,
        *,
        attachments: Iterable[tuple[str, str, bytes]] = (),
        compression: Literal["zstd", "lz4", "none"] = "zstd",
        jpeg_quality: int = DEFAULT_JPEG_QUALITY,
        observer: TickObserver | None = None,
        target: Callable[[], tuple[float, ...]] | None = None,
        until: Callable[[Observation, Command], bool] | None = None,
        scene: Callable[[], str | None] | None = None,
        opened: Callable[[Path], None] | None = None,
    ) -> None:
        self.path, self.robot = path, robot
        self._writer = SessionWriter(path, topics, metadata, attachments, compression=compression)
        self._loop_args = (source, workspace, loop, target, until, scene)
        self._quality, self._observer, self._opened = jpeg_quality, observer, opened
        self._pipe: TickWriter | None = None
        self._loop: LoopRun | None = None
        self._outcome: SessionOutcome | None = None

    def __enter__(self) -> SessionRun:
        w = self._writer.__enter__()
        if self._opened is not None:
            self._opened(w.part_path)
        cameras = {c.name: c for c in getattr(self.robot, "cameras", ())}
        self._pipe = TickWriter(w, self._quality, self._observer, cameras)
        source, workspace, loop, target, until, scene = self._loop_args
        self._loop = LoopRun(self.robot, source, workspace, self._pipe, loop, target=target, until=until, scene=scene)
        return self

    @property
    def loop(self) -> LoopRun:
        """The session's loop, stepped by the caller (or by `run_session`)."""
        if self._loop is None:
            raise RecorderError(f"the session {self.path} is not open: enter it first")
        return self._loop

    def finish(
        self, stats: LoopStats, summary: Callable[[LoopStats], Mapping[str, str]] | None = None
    ) -> SessionOutcome:
        """Waits for the writer, writes the summary record (frames, recorded and total time, takeovers, how it
        ended, plus `summary(stats)`) and closes the file; once (a second call returns the first outcome)."""
        if self._outcome is not None:
            return self._outcome
        assert self._pipe is not None, "finish() of a session that was never entered"
        self._pipe.join()
        w, rate = self._writer, self.robot.rate_hz
        frames = w.counts[IMAGE.name]
        record = {
            "frames": str(frames),
            "recorded_s": f"{stats.recorded_ticks / rate:.3f}",
            "duration_s": f"{stats.ticks / rate:.3f}",
            "takeovers": str(stats.takeovers),
            "takeover_s": f"{stats.takeover_ticks / rate:.3f}",
            "stale_image_ticks": str(stats.stale_ticks),
            "ended": "interrupted" if stats.interrupted else "complete",
        }
        if summary is not None:
            record.update(summary(stats))
        w.add_metadata(SUMMARY_METADATA, record)
        w.__exit__(None, None, None)
        self._outcome = SessionOutcome(self.path, frames, stats)
        return self._outcome

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        if self._outcome is not None or self._pipe is None:
            return
        if kind is None:
            self.finish(self.loop.stats(interrupted=True))
            return
        try:
            self._pipe.join()
        finally:
            self._writer.__exit__(kind, error, tb)


def run_session(
    robot: Robot,
    source: CommandSource,
    workspace: Workspace,
    path: Path,
    topics: Iterable[TopicSpec],
    metadata: Mapping[str, Mapping[str, str]],
    loop: LoopConfig,
    *,
    attachments: Iterable[tuple[str, str, bytes]] = (),
    compression: Literal["zstd", "lz4", "none"] = "zstd",
    jpeg_quality: int = DEFAULT_JPEG_QUALITY,
    observer: TickObserver | None = None,
    target: Callable[[], tuple[float, ...]] | None = None,
    until: Callable[[Observation, Command], bool] | None = None,
    progress: Callable[[int, int], None] | None = None,
    summary: Callable[[LoopStats], Mapping[str, str]] | None = None,
    scene: Callable[[], str | None] | None = None,
    opened: Callable[[Path], None] | None = None,
) -> SessionOutcome:
    """One session file around one loop: opens the writer, runs the loop (`loop.run_loop`'s), writes the
    summary record (frames, recorded and total time, takeovers, how it ended, plus `summary(stats)`), closes
    the file.

    A KeyboardInterrupt ends the loop early and the file is still finished (`stats.interrupted`); any other
    error still leaves a complete file, with what was captured, before it propagates. `opened` is told the
    growing file's path (`NAME.mcap.part`) before the first tick.
    """
    session = SessionRun(
        robot,
        source,
        workspace,
        path,
        topics,
        metadata,
        loop,
        attachments=attachments,
        compression=compression,
        jpeg_quality=jpeg_quality,
        observer=observer,
        target=target,
        until=until,
        scene=scene,
        opened=opened,
    )
    with session:
        return session.finish(drive(session.loop, robot, progress), summary)
