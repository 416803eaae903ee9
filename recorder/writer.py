"""A crash-safe MCAP session writer (ROS 2 profile).

The file grows as ``NAME.mcap.part``. The chunk in progress is closed and handed to the OS at least every
`flush_interval_s` of session clock *and* of wall clock, and the file is fsynced at least once a wall-clock
second, so a killed process loses at most the last second; `demotape recover` turns such a ``.part`` into a
complete file. A clean close writes the summary and index, fsyncs, and renames to ``NAME.mcap``, never over
an existing file.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Literal

from mcap.writer import CompressionType, Writer

from demotape._version import __version__

from . import ros2
from .errors import RecorderError
from .topics import TopicSpec

PART_SUFFIX = ".part"
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class SessionWriter:
    """Writes one session MCAP; a context manager whose exit always leaves a complete, renamed file.

    Args:
        path: the final file name (``*.mcap``); the data goes to ``path + '.part'`` until close.
        topics: the channels to register, each with its ROS 2 schema.
        metadata: MCAP metadata records to write first, name -> string map.
        attachments: (name, media type, bytes) to attach first.
        flush_interval_s: longest stretch of session or wall clock [s] held in the open chunk.
        fsync_interval_s: longest wall-clock stretch [s] between fsyncs.
        compression: chunk compression, "zstd", "lz4" or "none".
        clock: the wall clock [s] (monotonic), injectable for tests.
    """

    def __init__(
        self,
        path: str | Path,
        topics: Iterable[TopicSpec],
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        attachments: Iterable[tuple[str, str, bytes]] = (),
        flush_interval_s: float = 0.5,
        fsync_interval_s: float = 1.0,
        compression: Literal["zstd", "lz4", "none"] = "zstd",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + PART_SUFFIX)
        if compression not in _COMPRESSION:
            raise RecorderError(f"unknown compression {compression!r}; valid: {sorted(_COMPRESSION)}")
        if self.path.exists():
            raise RecorderError(f"refusing to overwrite {self.path}")
        try:
            self._file: IO[bytes] | None = open(self.part_path, "xb")  # noqa: SIM115 - closed in close()
        except FileExistsError:
            raise RecorderError(f"{self.part_path} exists: another recording is in progress or crashed") from None
        except OSError as err:
            raise RecorderError(f"cannot create {self.part_path}: {err.strerror}") from None
        self._clock = clock
        self._flush_ns = int(flush_interval_s * 1e9)
        self._flush_s = flush_interval_s
        self._fsync_s = fsync_interval_s
        self._mcap = Writer(self._file, chunk_size=4 * 1024 * 1024, compression=_COMPRESSION[compression])
        self._mcap.start(profile="ros2", library=f"demotape {__version__}")
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for spec in topics:
            if spec.msgtype not in schemas:
                schemas[spec.msgtype] = self._mcap.register_schema(
                    spec.msgtype, "ros2msg", ros2.schema_text(spec.msgtype)
                )
            self._channels[spec.name] = self._mcap.register_channel(
                spec.name, "cdr", schemas[spec.msgtype], {"offered_qos_profiles": ros2.OFFERED_QOS}
            )
            self._sequence[spec.name] = 0
            self.counts[spec.name] = 0
        for name, values in (metadata or {}).items():
            self._mcap.add_metadata(name, dict(values))
        for name, media_type, data in attachments:
            self._mcap.add_attachment(0, 0, name, media_type, data)
        self._last_flush_log: int | None = None
        self._last_flush_wall = self._last_fsync_wall = clock()
        self.sync()

    @property
    def closed(self) -> bool:
        """True once the file has been finished."""
        return self._file is None

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Adds one message; log_time = publish_time = the capture time on the session clock [ns]."""
        if self._file is None:
            raise RecorderError(f"session writer for {self.path} is closed")
        try:
            channel = self._channels[topic]
        except KeyError:
            raise RecorderError(f"no channel {topic!r}; registered: {', '.join(self._channels)}") from None
        self._mcap.add_message(channel, log_time_ns, data, log_time_ns, self._sequence[topic])
        self._sequence[topic] += 1
        self.counts[topic] += 1
        if self._last_flush_log is None:
            self._last_flush_log = log_time_ns
        now = self._clock()
        if log_time_ns - self._last_flush_log >= self._flush_ns or now - self._last_flush_wall >= self._flush_s:
            self._last_flush_log = log_time_ns
            self._last_flush_wall = now
            self._mcap.flush()
            if now - self._last_fsync_wall >= self._fsync_s:
                self.sync()

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Adds a metadata record (e.g. the session summary, known only at the end)."""
        if self._file is None:
            raise RecorderError(f"session writer for {self.path} is closed")
        self._mcap.add_metadata(name, dict(values))

    def sync(self) -> None:
        """Closes the open chunk, flushes and fsyncs the file."""
        if self._file is None:
            return
        self._mcap.flush()
        os.fsync(self._file.fileno())
        self._last_fsync_wall = self._clock()

    def close(self) -> Path:
        """Writes the summary and indexes, fsyncs and renames to the final name; returns it."""
        if self._file is None:
            return self.path
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._file = None
        try:
            # link + unlink: unlike rename, link fails instead of replacing a file that appeared meanwhile.
            os.link(self.part_path, self.path)
        except FileExistsError:
            raise RecorderError(
                f"{self.path} appeared while recording; the session is kept in {self.part_path}"
            ) from None
        os.unlink(self.part_path)
        _fsync_dir(self.path.parent)
        return self.path

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        # Whatever ended the session, what was captured is kept as a complete file.
        self.close()
