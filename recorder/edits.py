"""Demo edits as data: drops and trims recorded beside a session, never written into it.

A session's edits live in a small JSON sidecar next to its MCAP (docs/format.md, "Edits"): `NAME.edits.json`
beside `NAME.mcap` (and beside `NAME.mcap.part` while it records, so the name holds after the rename or
`recover`). The sidecar is a log of edits keyed to the session id of the `demotape.session` record: `drop`
(whole demos), `trim` (keep one window of a demo), `keep` (a demo as recorded again) and, by removing the
last entry, `undo`. Readers (`info`, `slice`, `view`, `replay`, `check`) fold the log into a `DemoEdits` and
apply it to the demos of `demos.py`: the recording's bytes never change.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from demotape._io import write_text_atomic

from .errors import RecorderError

EDITS_FORMAT_VERSION = 1
EDITS_KIND = "demotape.edits"
SIDECAR_SUFFIX = ".edits.json"
OPS = ("drop", "trim", "keep")
I64 = npt.NDArray[np.int64]


def sidecar_path(session: str | Path) -> Path:
    """`DIR/NAME.edits.json` for `DIR/NAME.mcap` (and for `DIR/NAME.mcap.part`, the same file)."""
    p = Path(session)
    name = p.name.removesuffix(".part").removesuffix(".mcap")
    return p.with_name(name + SIDECAR_SUFFIX)


class Edit(NamedTuple):
    """One entry of the log.

    Attributes:
        op: "drop", "trim" or "keep".
        demos: the demos it applies to (indices of `demos.py`: the n-th record-button press is demo n).
        start_s: trim only: the kept window starts this long after the demo's start [s].
        end_s: trim only: ... and ends this long after it [s].
        by: who made it ("demotape demos drop", "discard button", "discard key", ...).
        at: when, ISO 8601 UTC.
    """

    op: str
    demos: tuple[int, ...]
    start_s: float | None = None
    end_s: float | None = None
    by: str = ""
    at: str = ""

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"op": self.op, "demos": list(self.demos)}
        if self.op == "trim":
            d.update(start_s=self.start_s, end_s=self.end_s)
        return {**d, "by": self.by, "at": self.at}


@dataclass(frozen=True)
class DemoEdits:
    """The log folded: what readers apply.

    Attributes:
        dropped: demos left out whole.
        trims: demo -> (start, end) of its kept window [s after the demo's start].
    """

    dropped: frozenset[int] = frozenset()
    trims: dict[int, tuple[float, float]] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.dropped or self.trims)

    def to_dict(self) -> dict[str, Any]:
        """Plain values (the shard manifest's `edits`)."""
        return {"dropped": sorted(self.dropped), "trimmed": {str(k): list(v) for k, v in sorted(self.trims.items())}}


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


@dataclass(frozen=True)
class EditLog:
    """A session's edits, in the order they were made.

    Attributes:
        session_id: the session they belong to (its `demotape.session` record's `session_id`).
        edits: the log.
        path: the sidecar file.
    """

    session_id: str
    edits: tuple[Edit, ...] = ()
    path: Path | None = None

    def state(self) -> DemoEdits:
        """The log folded: a drop adds demos, a trim sets a demo's window, a keep restores demos whole."""
        dropped: set[int] = set()
        trims: dict[int, tuple[float, float]] = {}
        for e in self.edits:
            if e.op == "drop":
                dropped |= set(e.demos)
            elif e.op == "trim":
                for d in e.demos:
                    trims[d] = (float(e.start_s or 0.0), float(e.end_s or 0.0))
            else:
                dropped -= set(e.demos)
                for d in e.demos:
                    trims.pop(d, None)
        return DemoEdits(frozenset(dropped), trims)

    def to_json(self, session_file: str) -> str:
        return json.dumps(
            {
                "format_version": EDITS_FORMAT_VERSION,
                "kind": EDITS_KIND,
                "session_id": self.session_id,
                "session_file": session_file,
                "edits": [e.to_dict() for e in self.edits],
            },
            indent=2,
        )


def _parse_edit(raw: Any, where: str, k: int) -> Edit:
    if not isinstance(raw, dict) or raw.get("op") not in OPS:
        raise RecorderError(f"{where}: edits[{k}] is not an edit (op one of {', '.join(OPS)})")
    demos = raw.get("demos")
    if not isinstance(demos, list) or not demos or not all(isinstance(d, int) and d >= 0 for d in demos):
        raise RecorderError(f"{where}: edits[{k}].demos must be a list of demo indices >= 0")
    start, end = raw.get("start_s"), raw.get("end_s")
    if raw["op"] == "trim" and not (
        isinstance(start, int | float) and isinstance(end, int | float) and 0 <= start < end and math.isfinite(end)
    ):
        raise RecorderError(f"{where}: edits[{k}] is a trim without 0 <= start_s < end_s")
    return Edit(
        raw["op"],
        tuple(demos),
        None if start is None else float(start),
        None if end is None else float(end),
        str(raw.get("by", "")),
        str(raw.get("at", "")),
    )


def load_edits(session: str | Path, session_id: str) -> EditLog:
    """The session's edits (an empty log when it has no sidecar).

    Args:
        session: the session file (`.mcap` or `.mcap.part`).
        session_id: its session id, which the sidecar must carry.

    Raises:
        RecorderError: the sidecar is not valid JSON, not an edits file of a readable version, malformed, or
            belongs to another session.
    """
    path = sidecar_path(session)
    try:
        text = path.read_text()
    except FileNotFoundError:
        return EditLog(session_id, (), path)
    except (OSError, UnicodeDecodeError) as err:
        raise RecorderError(f"cannot read {path}: {err}") from None
    try:
        raw = json.loads(text)
    except ValueError as err:
        raise RecorderError(f"{path} is not valid JSON ({err}); fix or delete it") from None
    if not isinstance(raw, dict) or raw.get("kind") != EDITS_KIND:
        raise RecorderError(f"{path} is not a demotape edits file (kind {EDITS_KIND!r})")
    if raw.get("format_version") != EDITS_FORMAT_VERSION:
        raise RecorderError(f"{path}: edits format_version {raw.get('format_version')!r} is not readable (readable: 1)")
    if raw.get("session_id") != session_id:
        raise RecorderError(
            f"{path} holds the edits of session {raw.get('session_id')!r}, not of {Path(session).name} "
            f"(session {session_id}); move it away or delete it"
        )
    entries = raw.get("edits")
    if not isinstance(entries, list):
        raise RecorderError(f"{path}: edits must be a list")
    return EditLog(session_id, tuple(_parse_edit(e, str(path), k) for k, e in enumerate(entries)), path)


def save_edits(session: str | Path, log: EditLog) -> Path:
    """Writes the log to the session's sidecar atomically (temporary, fsync, rename); returns its path."""
    path = sidecar_path(session)
    name = Path(session).name.removesuffix(".part")
    try:
        write_text_atomic(path, log.to_json(name) + "\n")
    except OSError as err:
        raise RecorderError(f"cannot write {path}: {err.strerror or err}") from None
    return path


def record_discard(session: str | Path, session_id: str, demo: int, by: str) -> bool:
    """Marks `demo` dropped while its session records (the discard button or key); False if it already was."""
    log = load_edits(session, session_id)
    if demo in log.state().dropped:
        return False
    save_edits(session, EditLog(session_id, (*log.edits, Edit("drop", (demo,), by=by, at=_now())), log.path))
    return True


def new_edit(
    op: str, demos: tuple[int, ...], by: str, start_s: float | None = None, end_s: float | None = None
) -> Edit:
    """An edit stamped now."""
    return Edit(op, demos, start_s, end_s, by, _now())


def removed_intervals(starts: npt.ArrayLike, ends: npt.ArrayLike, edits: DemoEdits) -> tuple[I64, I64]:
    """The session-clock stretches [ns] the edits take out: dropped demos whole, the parts of trimmed demos
    outside their windows; sorted, not overlapping.

    Args:
        starts, ends: each demo's [start, end) [ns] (`demos.demo_intervals`).
        edits: what to apply.
    """
    s, e = np.asarray(starts, dtype=np.int64), np.asarray(ends, dtype=np.int64)
    a: list[int] = []
    b: list[int] = []
    for d in range(len(s)):
        if d in edits.dropped:
            a.append(int(s[d]))
            b.append(int(e[d]))
        elif d in edits.trims:
            lo, hi = edits.trims[d]
            keep_a = min(int(s[d]) + round(lo * 1e9), int(e[d]))
            keep_b = min(int(s[d]) + round(hi * 1e9), int(e[d]))
            a += [int(s[d]), keep_b]
            b += [keep_a, int(e[d])]
    pairs = sorted((x, y) for x, y in zip(a, b, strict=True) if y > x)
    return np.array([p[0] for p in pairs], dtype=np.int64), np.array([p[1] for p in pairs], dtype=np.int64)


def removed_before(query: npt.ArrayLike, a: I64, b: I64) -> I64:
    """Per query stamp [ns]: how much of the removed stretches [a, b) lies before it [ns]."""
    q = np.asarray(query, dtype=np.int64)
    if len(a) == 0:
        return np.zeros(len(q), dtype=np.int64)
    lengths = b - a
    before = np.r_[0, np.cumsum(lengths)]
    k = np.searchsorted(a, q, side="right")  # stretches starting at or before q
    last = np.maximum(k - 1, 0)
    partial = np.minimum(q - a[last], lengths[last])
    return np.where(k > 0, before[last] + partial, 0).astype(np.int64)


def apply_edits(stamps: npt.ArrayLike, demo: I64, starts: npt.ArrayLike, edits: DemoEdits) -> I64:
    """Per frame: its demo after the edits, -1 where a drop or a trim leaves it out.

    Args:
        stamps: the frames' stamps [ns].
        demo: their demo as recorded (`demos.demo_at`), -1 outside demos.
        starts: each demo's start [ns].
        edits: what to apply.
    """
    out = np.array(demo, dtype=np.int64, copy=True)
    if not edits:
        return out
    t = np.asarray(stamps, dtype=np.int64)
    s = np.asarray(starts, dtype=np.int64)
    for d in edits.dropped:
        out[out == d] = -1
    for d, (lo, hi) in edits.trims.items():
        if d >= len(s) or d in edits.dropped:
            continue
        offset = t - s[d]
        out[(out == d) & ((offset < round(lo * 1e9)) | (offset >= round(hi * 1e9)))] = -1
    return out


def unknown_demos(edits: DemoEdits, demos: int) -> list[int]:
    """The demos the edits name that the recording does not have (a sidecar of a longer recording)."""
    return sorted(d for d in {*edits.dropped, *edits.trims} if d >= demos)
