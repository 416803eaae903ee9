"""Reading any MCAP file message by message, tolerant of foreign layouts and truncated tails.

Downstream rooms (dataset, player) read recordings through this, never through the indexed reader alone:
a crashed session or another writer's layout reads the same way, and the caller learns where it broke.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

from mcap.records import Channel, Message, Metadata, Schema

from ._scan import ScanState, scan
from .errors import RecorderError


class McapMessage(NamedTuple):
    """One message: its topic, schema name (None when schemaless), encoding, log time [ns] and payload."""

    topic: str
    schema: str | None
    encoding: str
    log_time: int
    data: bytes


class McapStream:
    """Iterates the messages of an MCAP file in file order; afterwards says what it found.

    Attributes (filled while iterating):
        metadata: metadata records, name -> string map.
        state: integrity: `complete`, and `broke_at` / `reason` where the file broke.
        skipped: messages whose channel was never defined.

    Example:
        stream = McapStream(path)
        for msg in stream:
            ...
        if not stream.state.complete: warn(stream.state.reason)
    """

    def __init__(self, path: str | Path, topics: set[str] | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise RecorderError(f"no such file: {self.path}")
        self.topics = topics
        self.metadata: dict[str, dict[str, str]] = {}
        self.state = ScanState()
        self.skipped = 0

    def __iter__(self) -> Iterator[McapMessage]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, tuple[str, str | None, str]] = {}
        try:
            for rec in scan(self.path, self.state):
                if isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        self.skipped += 1
                    elif self.topics is None or ch[0] in self.topics:
                        yield McapMessage(ch[0], ch[1], ch[2], rec.log_time, rec.data)
                elif isinstance(rec, Channel):
                    schema = schemas.get(rec.schema_id)
                    channels[rec.id] = (rec.topic, schema.name if schema else None, rec.message_encoding)
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Metadata):
                    self.metadata[rec.name] = dict(rec.metadata)
        except PermissionError:
            raise RecorderError(f"cannot read {self.path}: permission denied") from None
        if self.state.broke_at == 0:
            raise RecorderError(f"{self.path} is not an MCAP file: {self.state.reason}")
