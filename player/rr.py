"""What every demotape view shares: the lazy rerun import, application ids, timelines, gap breaks, saving.

Rerun keeps one blueprint per application id, so each kind of view has its own id: a session, a replay and a
deploy report opened in one viewer each keep their own layout (two sessions share the session layout).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import PlayerError

APP_IDS: dict[str, str] = {
    "session": "demotape-session",
    "replay": "demotape-replay",
    "deploy": "demotape-deploy",
    "experiment": "demotape-experiment",
}


def rerun() -> Any:
    """The rerun module, or an error naming the package to install."""
    try:
        import rerun as rr
    except ImportError:
        raise PlayerError("viewing needs rerun-sdk 0.41: pip install 'rerun-sdk[catalog]==0.41.*'") from None
    return rr


def new_recording(kind: str, recording_id: str) -> Any:
    """A recording stream of one kind of view (a key of APP_IDS) that does not touch the global one."""
    return rerun().RecordingStream(APP_IDS[kind], recording_id=recording_id)


def break_gaps(
    stamps: npt.NDArray[np.int64],
    values: npt.NDArray[np.float64],
    groups: npt.NDArray[np.int64] | None = None,
    max_gap_ns: int | None = None,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """The series with a NaN row inside every gap, so a plot draws no line across it.

    A gap is a step longer than `max_gap_ns` (default: 3 x the median step, so jitter is not a gap) or a
    change of `groups` (a demo, a replay window, a trial). The NaN row sits half way through the gap.

    Args:
        stamps: sorted times [ns], N.
        values: N or N x k.
        groups: N labels; consecutive rows with different labels are never joined.
        max_gap_ns: the longest step drawn as a line [ns].

    Returns:
        (stamps, values) with the NaN rows inserted.
    """
    stamps = np.asarray(stamps, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    if len(stamps) < 2:
        return stamps, values
    step = np.diff(stamps)
    if max_gap_ns is None:
        positive = step[step > 0]
        max_gap_ns = int(3 * np.median(positive)) if len(positive) else 0
    cut = step > max_gap_ns
    if groups is not None:
        cut |= np.diff(np.asarray(groups)) != 0
    at = np.flatnonzero(cut)
    if len(at) == 0:
        return stamps, values
    nan_rows = np.full((len(at), *values.shape[1:]), np.nan)
    return (
        np.insert(stamps, at + 1, stamps[at] + step[at] // 2),
        np.insert(values, at + 1, nan_rows, axis=0),
    )


def save_rrd(out: Path, rec: Any, blueprint: Any, fill: Callable[[], None]) -> Path:
    """Saves what `fill` logs into `rec` to `out` atomically (written as OUT.part, then renamed).

    Raises:
        PlayerError: `out` exists, its folder does not, or the file cannot be written.
    """
    if out.exists():
        raise PlayerError(f"{out} exists; choose another name or delete it")
    if not out.parent.is_dir():
        raise PlayerError(f"cannot write {out}: {out.parent} is not a directory")
    tmp = out.with_name(out.name + ".part")
    try:
        try:
            rec.save(str(tmp), default_blueprint=blueprint)
        except RuntimeError as err:  # rerun reports I/O failures as RuntimeError
            raise PlayerError(f"cannot write {out}: {err}") from None
        fill()
        rec.flush()
        rec.disconnect()
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(out)
    return out


def show(rec: Any, blueprint: Any, fill: Callable[[], None], spawn: bool, serve: bool) -> None:
    """Streams what `fill` logs to a spawned viewer or a gRPC server (printing its URL)."""
    if spawn:
        rec.spawn(default_blueprint=blueprint)
    elif serve:
        print(rec.serve_grpc(default_blueprint=blueprint))
    fill()
    rec.flush()
