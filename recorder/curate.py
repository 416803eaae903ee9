"""`demotape demos drop|trim|keep|undo`: curation as edits beside a session, checked before they are written.

Every edit is checked against the recording's demos (from the record button, `demos.py`) and the edits made
so far; a bad one raises with one line and writes nothing. See `edits.py` for the sidecar.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .edits import Edit, EditLog, load_edits, new_edit, save_edits
from .errors import RecorderError
from .read import read_session
from .topics import RECORDING, SESSION_METADATA
from .writer import PART_SUFFIX


class SessionDemos(NamedTuple):
    """A session's demos as recorded, read from its record-button topic.

    Attributes:
        path: the file.
        session_id: its session id.
        start_ns: its first message's log time [ns].
        end_ns: its last message's log time [ns].
        starts: each demo's start [ns] (the press).
        ends: each demo's end [ns] (the release, or the file's end).
        complete: the file ends in a footer (not crashed or truncated).
    """

    path: Path
    session_id: str
    start_ns: int
    end_ns: int
    starts: npt.NDArray[np.int64]
    ends: npt.NDArray[np.int64]
    complete: bool

    def duration_s(self, demo: int) -> float:
        """How long demo `demo` lasted as recorded [s]."""
        return float(self.ends[demo] - self.starts[demo]) / 1e9


def session_demos(path: str | Path) -> SessionDemos:
    """Reads a session's demos (one pass; only the button messages are decoded).

    Raises:
        RecorderError: not a readable MCAP, or not a demotape session (edits are keyed to its session id).
    """
    path = Path(path)
    rec = read_session(path, (RECORDING,))
    if not rec.session_id:
        raise RecorderError(
            f"{path} is not a demotape session (no {SESSION_METADATA} metadata with a session_id): "
            "edits are kept per session id"
        )
    first, end = rec.log_span or (0, 0)
    starts, ends = rec.demo_intervals(end)
    return SessionDemos(path, rec.session_id, first, end, starts, ends, rec.state.complete)


def _check_demos(demos: tuple[int, ...], info: SessionDemos) -> None:
    n = len(info.starts)
    if not demos:
        raise RecorderError("give at least one demo index")
    bad = [d for d in demos if not 0 <= d < n]
    if bad:
        valid = f"0-{n - 1}" if n else "none: the session has no demos"
        raise RecorderError(f"{info.path.name} has no demo {bad[0]} (valid: {valid})")
    if len(set(demos)) != len(demos):
        raise RecorderError(f"demo {next(d for d in demos if demos.count(d) > 1)} is given twice")


def _check_edit(edit: Edit, log: EditLog, info: SessionDemos) -> None:
    """Raises, naming the demo, where `edit` cannot follow the log."""
    _check_demos(edit.demos, info)
    state = log.state()
    if edit.op == "drop":
        again = [d for d in edit.demos if d in state.dropped]
        if again:
            raise RecorderError(f"demo {again[0]} is already dropped")
    elif edit.op == "keep":
        as_is = [d for d in edit.demos if d not in state.dropped and d not in state.trims]
        if as_is:
            raise RecorderError(f"demo {as_is[0]} is neither dropped nor trimmed: nothing to keep")
    else:
        (d,) = edit.demos
        if d in state.dropped:
            raise RecorderError(f"demo {d} is dropped; `demotape demos keep` it before trimming")
        if d in state.trims:
            lo, hi = state.trims[d]
            raise RecorderError(
                f"demo {d} is already trimmed to {lo:g}-{hi:g} s; trims do not stack: "
                f"`demotape demos keep {d}` (or `undo`) first"
            )
        duration = info.duration_s(d)
        start, end = edit.start_s or 0.0, edit.end_s if edit.end_s is not None else duration
        if not 0 <= start < end <= duration + 1e-9:
            raise RecorderError(
                f"trim of demo {d} needs 0 <= --start < --end <= its duration {duration:.3f} s, got {start:g}-{end:g}"
            )


def edit_session(
    path: str | Path, op: str, demos: tuple[int, ...], start_s: float | None = None, end_s: float | None = None
) -> tuple[EditLog, Edit]:
    """Adds one edit to a session's sidecar, after checking it against the recording and the log.

    Args:
        path: a finished session file.
        op: "drop", "trim" (one demo) or "keep".
        demos: the demo indices.
        start_s: trim: the kept window's start after the demo's start [s] (default 0).
        end_s: trim: its end after the demo's start [s] (default: the demo's end).

    Returns:
        The new log and the edit added.

    Raises:
        RecorderError: one line, and nothing written: an unknown demo, a second trim of a demo, a window
            outside the demo, a sidecar of another session or a corrupt one, a file still recording.
    """
    path = Path(path)
    if path.name.endswith(PART_SUFFIX):
        raise RecorderError(f"{path} is still recording or crashed; `demotape recover` it before editing")
    if op not in ("drop", "trim", "keep"):
        raise RecorderError(f"unknown edit {op!r} (known: drop, trim, keep)")
    if op == "trim" and len(demos) != 1:
        raise RecorderError("trim one demo at a time")
    info = session_demos(path)
    log = load_edits(path, info.session_id)
    if op == "trim":
        end = end_s if end_s is not None else info.duration_s(demos[0]) if 0 <= demos[0] < len(info.starts) else None
        edit = new_edit(op, demos, f"demotape demos {op}", start_s or 0.0, end)
    else:
        edit = new_edit(op, demos, f"demotape demos {op}")
    _check_edit(edit, log, info)
    new = EditLog(info.session_id, (*log.edits, edit), log.path)
    save_edits(path, new)
    return new, edit


def undo_edit(path: str | Path) -> tuple[EditLog, Edit]:
    """Removes the last edit of a session's sidecar; returns the new log and the edit removed.

    Raises:
        RecorderError: no edits to undo, or a sidecar that cannot be read.
    """
    path = Path(path)
    if path.name.endswith(PART_SUFFIX):
        raise RecorderError(f"{path} is still recording or crashed; `demotape recover` it before editing")
    info = session_demos(path)
    log = load_edits(path, info.session_id)
    if not log.edits:
        raise RecorderError(f"{path.name} has no edits to undo")
    new = EditLog(info.session_id, log.edits[:-1], log.path)
    save_edits(path, new)
    return new, log.edits[-1]
