"""The one session reader: a session MCAP in one tolerant pass, decoded through the topic registry.

`read_session` walks the file once with `McapStream` (so crashed `.part` files, truncated files and other writers'
layouts read too), decodes the topics asked for with their registry decoders (`topics.py`) and returns them as
stamp-ordered arrays, beside the session's metadata, its summary, its demo edits (the sidecar) and its demos.
Every reader of sessions (the player's view and replay, `check`, the slicer, `demos`, the lab's trial views)
reads through it; readers that pick topics by type after the pass (the slicer, for other ROS 2 files) have the
messages of those types kept undecoded, and decode the ones they pick with `decode_messages`.

Malformed input is tolerated the same way everywhere: a message of a type the topic does not accept (or not CDR)
is skipped and noted (`TopicRead.foreign`), a message whose CDR does not decode is skipped and counted (or kept
as a bad row, or raised, as the caller asks), and a row whose stamp is past 2^63 - 1 ns (a corrupt uint64 log
time; no int64 stamp array holds it) is dropped and counted.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from ._scan import ScanState
from .demos import demo_intervals
from .edits import EditLog, load_edits
from .errors import RecorderError
from .reader import McapMessage, McapStream
from .ros2 import deserialize, stamp_ns
from .topics import RECORDING, SESSION_METADATA, SUMMARY_METADATA, TOPICS, TopicSpec, camera_of, resolve

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
MAX_STAMP_NS = 2**63 - 1
# What becomes of a message whose CDR does not decode (or that its decoder refuses): "skip" it, "keep" it as a
# row without a payload (stamped with its log time where it did not decode), or "raise" the RecorderError.
Bad = Literal["skip", "keep", "raise"]


class RawMessage(NamedTuple):
    """One message as stored: its ROS 2 type (None when schemaless), encoding, log time [ns] and payload."""

    schema: str | None
    encoding: str
    log_time: int
    data: bytes


@dataclass
class TopicRead:
    """One topic's messages decoded, in stamp order (ties in file order).

    Attributes:
        spec: the registry entry it was decoded by (its `name` is the topic read).
        stamps: header stamps [ns, session clock]; the log time where a message has no header or a zero stamp.
        values: (N, len(spec.columns)) float64 rows; (N, 0) for topics of bytes or text.
        payloads: per row, its bytes or text for topics without columns (None for a bad row kept); [] otherwise.
        file_stamps: the rows' stamps in file order (where stamps go backwards in the file, a check reports it).
        corrupt: messages of an accepted type whose CDR does not decode.
        unusable: messages that decode but that the decoder refuses (a JointState without the six joints).
        late: rows dropped for a stamp past 2^63 - 1 ns.
        foreign: the last message of a type the topic does not accept, as "TYPE (ENCODING)"; None where none.
    """

    spec: TopicSpec
    stamps: I64
    values: F64
    payloads: list[Any]
    file_stamps: I64
    corrupt: int = 0
    unusable: int = 0
    late: int = 0
    foreign: str | None = None

    def __len__(self) -> int:
        return len(self.stamps)


class _Rows:
    """Collects one topic's rows message by message (in file order), then sorts them by stamp."""

    def __init__(self, spec: TopicSpec, bad: Bad) -> None:
        if spec.decode is None:
            raise RecorderError(f"topic {spec.name} has no decoder in the registry")
        self.spec, self.bad = spec, bad
        self.stamps: list[int] = []
        self.rows: list[Any] = []
        self.corrupt = self.unusable = self.late = 0
        self.foreign: str | None = None

    def accepts(self, m: RawMessage) -> bool:
        return m.encoding == "cdr" and m.schema in self.spec.types

    def add(self, m: RawMessage) -> None:
        """Decodes one message of this topic (any type: a foreign one is noted and skipped)."""
        if not self.accepts(m):
            self.foreign = f"{m.schema or 'no schema'} ({m.encoding})"
            return
        assert m.schema is not None and self.spec.decode is not None  # accepts() says so
        try:
            msg = deserialize(m.data, m.schema)
        except RecorderError:
            self.corrupt += 1
            if self.bad == "raise":
                raise
            if self.bad == "keep":
                self._append(m.log_time, None)
            return
        t = stamp_ns(msg, m.log_time)
        if t > MAX_STAMP_NS:
            self.late += 1
            return
        value = self.spec.decode(msg)
        if value is None:
            self.unusable += 1
            if self.bad == "keep":
                self._append(t, None)
            return
        self._append(t, value)

    def _append(self, t: int, value: Any) -> None:
        if t > MAX_STAMP_NS:
            self.late += 1
            return
        self.stamps.append(t)
        self.rows.append(value)

    def finish(self) -> TopicRead:
        width = len(self.spec.columns)
        file_stamps = np.asarray(self.stamps, dtype=np.int64)
        order = np.argsort(file_stamps, kind="stable")
        if width:
            nan = (float("nan"),) * width
            values = np.asarray([nan if r is None else r for r in self.rows], dtype=np.float64).reshape(-1, width)
            values, payloads = values[order], []
        else:
            values, payloads = np.zeros((len(order), 0)), [self.rows[i] for i in order]
        return TopicRead(
            self.spec,
            file_stamps[order],
            values,
            payloads,
            file_stamps,
            self.corrupt,
            self.unusable,
            self.late,
            self.foreign,
        )


def decode_messages(messages: Iterable[RawMessage], spec: TopicSpec, bad: Bad = "skip") -> TopicRead:
    """Decodes one topic's messages (in file order) with a registry entry's decoder.

    Args:
        messages: the topic's messages, as stored, in file order.
        spec: the entry to decode by (another name, more accepted types or another decoder: `spec._replace`).
        bad: what becomes of a message that does not decode (see `Bad`).

    Raises:
        RecorderError: with `bad="raise"`, the first message that does not decode.
    """
    rows = _Rows(spec, bad)
    for m in messages:
        rows.add(m)
    return rows.finish()


def decode_metadata(record: dict[str, str]) -> dict[str, Any]:
    """A metadata record with its JSON values (objects and lists) decoded; other values stay text."""
    out: dict[str, Any] = {}
    for key, value in record.items():
        try:
            out[key] = json.loads(value) if value[:1] in "{[" else value
        except ValueError:
            out[key] = value
    return out


@dataclass
class SessionRead:
    """A session file as `read_session` read it.

    Attributes:
        path: the file.
        topics: each topic asked for, by name (an empty `TopicRead` where the file has none of it).
        records: every metadata record as stored (name -> string map).
        state: the file's integrity: `complete`, and `broke_at` / `reason` where it broke.
        log_span: the first and last log time of any message in the file [ns], None without messages.
        types: per topic collected, the ROS 2 type of its last message (an asked-for topic's accepted messages,
            and every message of a type in `by_type`).
        raw: the messages of the types in `by_type`, undecoded, per topic, in file order.
        last_log_time: per topic collected, its newest log time [ns].
        late: messages skipped for a log time past 2^63 - 1 ns (with `skip_late`).
    """

    path: Path
    topics: dict[str, TopicRead]
    records: dict[str, dict[str, str]]
    state: ScanState
    log_span: tuple[int, int] | None = None
    types: dict[str, str | None] = field(default_factory=dict)
    raw: dict[str, list[RawMessage]] = field(default_factory=dict)
    last_log_time: dict[str, int] = field(default_factory=dict)
    late: int = 0

    @property
    def is_session(self) -> bool:
        """Whether the file is a demotape session (it has a `demotape.session` record)."""
        return SESSION_METADATA in self.records

    @property
    def session(self) -> dict[str, str]:
        """The `demotape.session` record as stored (strings), {} for other files."""
        return self.records.get(SESSION_METADATA, {})

    @property
    def metadata(self) -> dict[str, Any]:
        """The `demotape.session` record with its JSON values decoded, {} for other files."""
        return decode_metadata(self.session)

    @property
    def summary(self) -> dict[str, str]:
        """The `demotape.summary` record, {} for crashed and foreign files."""
        return self.records.get(SUMMARY_METADATA, {})

    @property
    def session_id(self) -> str:
        """The session id, "" for files without one."""
        return self.session.get("session_id", "")

    def edit_log(self) -> EditLog | None:
        """The session's demo edits (its sidecar, docs/format.md), None for a file without a session id.

        Raises:
            RecorderError: a sidecar that cannot be used.
        """
        return load_edits(self.path, self.session_id) if self.session_id else None

    def demo_intervals(self, end_ns: int) -> tuple[I64, I64]:
        """Each demo's [start, end) [ns] as recorded, from the record button (empty without it).

        Args:
            end_ns: where a demo still on at the last button message ends (the end of the file) [ns].
        """
        button = self.topics.get(RECORDING.name)
        if button is None or not len(button):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        starts, ends = demo_intervals(button.stamps, button.values[:, 0] > 0.5, end_ns)
        return starts.astype(np.int64, copy=False), ends.astype(np.int64, copy=False)

    def read(self, topic: str, spec: TopicSpec, bad: Bad = "skip") -> TopicRead:
        """Decodes a topic collected by type (`by_type`) with `spec`'s decoder (named `topic`)."""
        return decode_messages(self.raw.get(topic, ()), spec._replace(name=topic), bad)


def read_session(
    path: str | Path,
    topics: Iterable[TopicSpec] | None = None,
    *,
    bad: Bad = "skip",
    by_type: Iterable[str] = (),
    skip_late: bool = False,
) -> SessionRead:
    """Reads a session MCAP (or any ROS 2 MCAP) in one pass: a crashed or truncated file gives what is complete.

    Args:
        path: the file.
        topics: the topics to decode (registry entries, or entries `_replace`d for another name, other accepted
            types or another decoder); None: every topic of the registry, and each named camera's the file holds
            (`/camera/NAME/...`: `topics.resolve`).
        bad: what becomes of a message of these topics that does not decode (see `Bad`).
        by_type: ROS 2 types whose messages are kept undecoded on any topic (`SessionRead.raw`), for a reader
            that picks its topics by type (`SessionRead.read` decodes one).
        skip_late: skip collected messages logged past 2^63 - 1 ns (counted in `SessionRead.late`).

    Raises:
        RecorderError: no such file, not readable, not an MCAP file, or (`bad="raise"`) a message that does not
            decode.
    """
    every = topics is None  # the registry's topics, and every named camera's the file has
    specs = list(TOPICS.values()) if topics is None else list(topics)
    collect = _Collect(specs, bad, frozenset(by_type), skip_late, every)
    stream = McapStream(path)
    for m in stream:
        collect.add(m)
    return SessionRead(
        path=stream.path,
        topics={name: r.finish() for name, r in collect.rows.items()},
        records=stream.metadata,
        state=stream.state,
        log_span=collect.span,
        types=collect.types,
        raw=dict(collect.raw),
        last_log_time=collect.last,
        late=collect.late,
    )


class _Collect:
    """What `read_session` gathers message by message: the asked-for topics' rows, the messages kept by type, and
    per topic collected its type and newest log time."""

    def __init__(
        self, specs: Sequence[TopicSpec], bad: Bad, by_type: frozenset[str], skip_late: bool, cameras: bool = False
    ) -> None:
        self.rows = {spec.name: _Rows(spec, bad) for spec in specs}
        self.bad, self.cameras = bad, cameras
        self.by_type, self.skip_late = by_type, skip_late
        self.span: tuple[int, int] | None = None
        self.types: dict[str, str | None] = {}
        self.raw: dict[str, list[RawMessage]] = defaultdict(list)
        self.last: dict[str, int] = {}
        self.late = 0

    def add(self, m: McapMessage) -> None:
        t = m.log_time
        self.span = (t, t) if self.span is None else (min(self.span[0], t), max(self.span[1], t))
        message = RawMessage(m.schema, m.encoding, t, m.data)
        named = self.rows.get(m.topic)
        if named is None and self.cameras and camera_of(m.topic) is not None:
            spec = resolve(m.topic)
            if spec is not None:
                named = self.rows[m.topic] = _Rows(spec, self.bad)
        typed = m.encoding == "cdr" and m.schema in self.by_type
        if not typed and (named is None or not named.accepts(message)):
            if named is not None:
                named.add(message)  # notes the foreign type
            return
        self.types[m.topic] = m.schema
        if self.skip_late and t > MAX_STAMP_NS:
            self.late += 1
            return
        self.last[m.topic] = max(self.last.get(m.topic, t), t)
        if named is not None:
            named.add(message)
        if typed:
            self.raw[m.topic].append(message)
