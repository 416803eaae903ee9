"""A chunk policy over a recorded session: its input at each recorded tick, as the deploy loop built it live
(the trainer's `ChunkRunner`): every camera's latest frame at or before the wrist frame, decoded from the
recorded JPEG (what a deploy loop shows a policy), the flange pose and gripper opening in force at the frame,
and the wrench history of the ticks up to it, each tick's latest sample at or before its frame, oldest first.

The wrench history runs over the session's previous wrist frames whatever the record button said (a deploy
session's is its trial's, as live); a demo's first ticks thus see the ticks before the demo where training
repeated the demo's first row. Frames before the sensor's first sample have no wrench (the runner held still).

Its whole chunk per tick goes to Rerun under `CHUNK` (`log_chunks`: replay's .rrd and `view --policy`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import PlayerError
from .session import Series, SessionData, decode_rgb

WRIST = "wrist"  # demotape.robot.task.rig.WRIST_CAMERA: a PolicyInput's name of the wrist frame
CHUNK = "policy/chunk"  # + "/AXIS": a chunk policy's K predictions of that axis per tick


def _latest(stamps: npt.NDArray[np.int64], at: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Per stamp in `at`: the index of the latest of `stamps` at or before it, -1 where none is."""
    return np.searchsorted(stamps, at, side="right") - 1


def _camera_frames(policy: Any, session: SessionData, stamps: npt.NDArray[np.int64]) -> dict[str, list[Any]]:
    """Per camera the policy reads (other than the wrist): its frame at each stamp, decoded (a frame decoded once
    however many ticks show it)."""
    out: dict[str, list[Any]] = {}
    for name in [c for c in getattr(policy, "cameras", ()) if c != WRIST]:
        camera = session.cameras.get(name)
        if camera is None:
            have = ", ".join(session.cameras) or "none"
            raise PlayerError(f"the policy reads camera {name!r}; {session.path} has other cameras: {have}")
        j = _latest(camera.stamps, stamps)
        if (j < 0).any():
            raise PlayerError(f"{session.path}: camera {name!r} has no frame before the first replayed tick")
        decoded = dict(zip(np.unique(j).tolist(), decode_rgb([camera.images[k] for k in np.unique(j)]), strict=True))
        out[name] = [decoded[k] for k in j.tolist()]
    return out


def _poses(policy: Any, session: SessionData, stamps: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """The flange pose (x, y, z, qx, qy, qz, qw) in force at each stamp (the first pose for ticks before any)."""
    if session.ee_pose is None or not len(session.ee_pose.stamps):
        if getattr(policy, "needs_state", False):
            raise PlayerError(f"the policy reads the flange pose, and {session.path} has no /robot/ee_pose")
        return np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (len(stamps), 1))
    return session.ee_pose.values[np.clip(_latest(session.ee_pose.stamps, stamps), 0, None), :7]


def _openings(series: Series | None, stamps: npt.NDArray[np.int64]) -> list[float | None]:
    if series is None or not len(series.stamps):
        return [None] * len(stamps)
    j = np.clip(_latest(series.stamps, stamps), 0, None)
    return [float(v) for v in series.values[j, 0]]


def _wrench_histories(
    session: SessionData, frames: npt.NDArray[np.int64], history: int
) -> list[npt.NDArray[np.float64] | None]:
    """Per replayed frame: the latest wrench sample at or before each of the last `history` wrist frames up to
    it, oldest first (None where no sample came before it)."""
    if session.wrench is None or not len(session.wrench.stamps):
        return [None] * len(frames)
    latest = _latest(session.wrench.stamps, session.image_stamps)
    out: list[npt.NDArray[np.float64] | None] = []
    for i in frames.tolist():
        ticks = latest[max(0, i - history + 1) : i + 1]
        ticks = ticks[ticks >= 0]
        out.append(session.wrench.values[ticks, :6] if len(ticks) else None)
    return out


def chunk_inputs(policy: Any, session: SessionData, frames: npt.NDArray[np.int64]) -> list[Any]:
    """The policy's `PolicyInput` at each of the session's wrist frames `frames` (see the module docstring).

    Raises:
        PlayerError: a camera the policy reads is not in the session, or the pose it reads.
    """
    from demotape.trainer import PolicyInput

    stamps = session.image_stamps[frames]
    wrist = decode_rgb([session.images[i] for i in frames.tolist()])
    others = _camera_frames(policy, session, stamps)
    poses = _poses(policy, session, stamps)
    openings = _openings(session.gripper_opening, stamps)
    wrenches = _wrench_histories(session, frames, max(1, int(getattr(policy, "wrench_history", 0))))
    return [
        PolicyInput(
            {WRIST: wrist[n], **{c: f[n] for c, f in others.items()}}, tuple(poses[n]), openings[n], wrenches[n]
        )
        for n in range(len(frames))
    ]


def policy_chunks(policy: Any, session: SessionData, frames: npt.NDArray[np.int64] | None = None) -> npt.NDArray[Any]:
    """A chunk policy's whole chunk at each of the given frames (all by default): N x K x A (A = 6, the twist
    [m/s, rad/s], or 7 with the gripper command last); a frame before the wrench sensor's first sample (for a
    policy that reads it) is NaN, as the deploy loop did not ask the policy there.

    Raises:
        PlayerError: an input the policy reads is not in the session.
    """
    index = np.arange(len(session.images)) if frames is None else frames
    reads_wrench = bool(getattr(policy, "wrench_history", 0))
    shape = (len(index), int(policy.chunk), int(policy.outputs))
    out = np.full(shape, np.nan)
    for a in range(0, len(index), 64):  # a batch of frames decoded at a time: memory bounded on a long session
        part = index[a : a + 64]
        for n, inputs in enumerate(chunk_inputs(policy, session, part)):
            if inputs.wrench is None and reads_wrench:
                continue
            out[a + n] = policy.act(inputs)
    return out


def log_chunks(rr: Any, rec: Any, times: list[Any], chunks: npt.NDArray[Any]) -> None:
    """A chunk policy's whole chunk per tick into a Rerun recording: per twist axis, `CHUNK/AXIS` holds K series
    ("+0" the tick's own action, what replay compares, to "+K-1", the action it predicted K - 1 ticks on), each
    at the predicting tick's time.

    Args:
        rr: the rerun module.
        rec: the recording stream.
        times: the ticks' time columns (as many rows as `chunks`).
        chunks: N x K x A (`policy_chunks`).
    """
    from demotape.robot import TWIST_AXES

    names = [f"+{j}" for j in range(chunks.shape[1])]
    for a, axis in enumerate(TWIST_AXES):
        rec.log(f"{CHUNK}/{axis}", rr.SeriesLines(names=names), static=True)
        columns = rr.Scalars.columns(scalars=np.ascontiguousarray(chunks[:, :, a], dtype=np.float64))
        rr.send_columns(f"{CHUNK}/{axis}", indexes=times, columns=columns, recording=rec)


def chunk_panels() -> list[Any]:
    """The chunk's plots, one per twist axis (a blueprint's row)."""
    import rerun.blueprint as rrb

    from demotape.robot import TWIST_AXES

    return [rrb.TimeSeriesView(name=f"chunk {axis}", origin=f"{CHUNK}/{axis}") for axis in TWIST_AXES]
