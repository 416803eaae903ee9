"""`demotape replay`: a policy run offline over every recorded (button-on) frame, measured against the teacher.

Per frame the teacher's twist is the one in force at the image (the latest /teleop/twist at or before it,
at most 100 ms old, as in training). The frame error used to rank time windows is dimensionless:
|policy - teacher| of the linear part over the teacher's RMS linear speed, plus the same for the angular part.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from demotape.dataset import twist_in_force
from demotape.robot import TWIST_AXES

from ._chunks import chunk_panels, log_chunks, policy_chunks
from .config import ReplayConfig
from .errors import PlayerError
from .session import SessionData, load_session, run_policy

AXES = TWIST_AXES
# What the report compares; a session's other sensors (cameras, wrench, gripper) are listed in `not_compared`:
# the policy sees the wrist camera alone and outputs the twist (a gripper action is not compared).
COMPARED = (
    "the policy's twist (vx, vy, vz, wx, wy, wz) from the wrist camera's frame with the teacher's /teleop/twist "
    "in force at that frame"
)
COMPARED_CHUNK = (
    "the chunk policy's first action's twist (vx, vy, vz, wx, wy, wz), from every camera it reads, the pose and "
    "the wrench history as recorded up to the frame, with the teacher's /teleop/twist in force at that frame; its "
    "whole chunk is in replay.rrd under policy/chunk/AXIS"
)


def sensor_topics(session: SessionData) -> list[str]:
    """The topics of a session's sensors beyond the wrist camera (what a twist replay does not compare)."""
    from demotape.recorder import topics

    out = [topics.camera_image(name).name for name in session.cameras]
    series = {
        topics.WRENCH.name: session.wrench,
        topics.GRIPPER_COMMAND.name: session.gripper_command,
        topics.GRIPPER_STATE.name: session.gripper_opening,
    }
    return out + [name for name, s in series.items() if s is not None]


class Frames(NamedTuple):
    """The replayed frames of one session."""

    session: SessionData
    frame: npt.NDArray[np.int64]  # camera frame numbers
    demo: npt.NDArray[np.int64]
    teacher: npt.NDArray[np.float64]  # N x 6
    policy: npt.NDArray[np.float64]  # N x 6
    chunks: npt.NDArray[np.float64] | None = None  # a chunk policy's N x K x A (its row 0's twist is `policy`)


def teacher_frames(
    session: SessionData,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """(frame numbers, demo ids, teacher twists) of the button-on frames that have a teacher twist."""
    if "teleop" not in session.twists:
        raise PlayerError(f"{session.path} has no /teleop/twist: nothing to compare the policy with")
    demo = session.demo_index()
    frames = np.flatnonzero(demo >= 0)
    tw = session.twists["teleop"]
    j = twist_in_force(session.image_stamps[frames], tw.stamps)
    ok = j >= 0
    ok &= np.all(np.isfinite(tw.values[np.maximum(j, 0)]), axis=1)
    return frames[ok], demo[frames[ok]], tw.values[j[ok]]


def _cosine(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> float | None:
    na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    ok = (na > 1e-9) & (nb > 1e-9)
    if not ok.any():
        return None
    return float(np.mean(np.sum(a[ok] * b[ok], axis=1) / (na[ok] * nb[ok])))


def metrics(teacher: npt.NDArray[np.float64], policy: npt.NDArray[np.float64]) -> dict[str, Any]:
    """Per-axis MAE and RMSE [m/s, rad/s], and the mean cosine similarity of the linear and angular parts
    (over frames where both vectors are non-zero)."""
    err = policy - teacher
    return {
        "frames": len(teacher),
        "mae": {a: float(np.mean(np.abs(err[:, k]))) for k, a in enumerate(AXES)} if len(err) else None,
        "rmse": {a: float(np.sqrt(np.mean(err[:, k] ** 2))) for k, a in enumerate(AXES)} if len(err) else None,
        "cosine_linear": _cosine(teacher[:, :3], policy[:, :3]),
        "cosine_angular": _cosine(teacher[:, 3:], policy[:, 3:]),
    }


def frame_error(teacher: npt.NDArray[np.float64], policy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Dimensionless per-frame error (see the module docstring)."""
    scale_v = max(float(np.sqrt(np.mean(np.sum(teacher[:, :3] ** 2, axis=1)))), 1e-6)
    scale_w = max(float(np.sqrt(np.mean(np.sum(teacher[:, 3:] ** 2, axis=1)))), 1e-6)
    d = policy - teacher
    return np.linalg.norm(d[:, :3], axis=1) / scale_v + np.linalg.norm(d[:, 3:], axis=1) / scale_w


def worst_windows(
    frames: list[Frames], errors: list[npt.NDArray[np.float64]], window_s: float, top: int
) -> list[dict[str, Any]]:
    """The `top` non-overlapping windows of `window_s` (inside one demo) with the highest mean frame error."""
    candidates = []
    span = int(window_s * 1e9)
    for f, e in zip(frames, errors, strict=True):
        stamps = f.session.image_stamps[f.frame]
        for demo in np.unique(f.demo):
            idx = np.flatnonzero(f.demo == demo)
            t = stamps[idx]
            step = max(span // 2, 1)
            for start in range(int(t[0]), int(t[-1]) + 1, step):
                inside = idx[(t >= start) & (t < start + span)]
                if len(inside):
                    candidates.append((float(e[inside].mean()), start, int(stamps[inside[-1]]), f, int(demo)))
    candidates.sort(key=lambda c: -c[0])
    chosen: list[tuple[float, int, int, Frames, int]] = []
    for c in candidates:
        if len(chosen) >= top:
            break
        if all(c[3] is not o[3] or c[2] < o[1] or c[1] > o[2] for o in chosen):
            chosen.append(c)
    return [
        {
            "session_id": f.session.session_id,
            "demo": demo,
            "start_ns": start,
            "end_ns": end,
            "start_s": (start - int(f.session.image_stamps[0])) / 1e9,
            "end_s": (end - int(f.session.image_stamps[0])) / 1e9,
            "mean_error": err,
        }
        for err, start, end, f, demo in chosen
    ]


class ReplayResult(NamedTuple):
    """The replay's outputs and its report (the content of report.json)."""

    report_path: Path
    rrd_path: Path
    mcap_path: Path
    report: dict[str, Any]


def _shard_sessions(path: Path) -> list[tuple[SessionData, npt.NDArray[np.int64]]]:
    """A shard's validation split as (session, demo per frame) pairs, one per source session."""
    from demotape.dataset import DatasetError, Shard

    from .session import Series

    try:
        # Verified: a modified shard would be replayed without a word otherwise (Parquet has no checksums on).
        table = Shard(path, verify=True).table(["stamp_ns", "session_id", "demo_index", "split", "image", *AXES])
    except DatasetError as err:
        raise PlayerError(str(err)) from err
    split = np.array(table.column("split").to_pylist())
    sids = np.array(table.column("session_id").to_pylist())
    out = []
    for sid in sorted(set(sids[split == "val"])):
        rows = np.flatnonzero((split == "val") & (sids == sid))
        stamps = table.column("stamp_ns").to_numpy()[rows].astype(np.int64)
        twists = np.stack([table.column(a).to_numpy()[rows] for a in AXES], axis=1).astype(np.float64)
        images = [table.column("image")[int(r)].as_py() for r in rows]
        session = SessionData(
            path / sid, stamps, images, {"teleop": Series(stamps, twists)}, None, None, None, {"session_id": sid}
        )
        out.append((session, table.column("demo_index").to_numpy()[rows].astype(np.int64)))
    if not out:
        raise PlayerError(f"{path} has no validation rows to replay")
    return out


def _chunk_frames(session: SessionData, index: Any, demo: Any, teacher: Any, policy: Any) -> Frames:
    """A chunk policy's replayed frames: its whole chunk per frame, its first action's twist compared; frames the
    deploy loop would not have asked it on (before the wrench sensor's first sample) are left out."""
    chunks = policy_chunks(policy, session, index)
    ok = np.all(np.isfinite(chunks[:, 0, :6]), axis=1)
    if not ok.any():
        raise PlayerError(f"{session.path}: no frame gives the chunk policy what it reads")
    return Frames(session, index[ok], demo[ok], teacher[ok], chunks[ok, 0, :6], chunks[ok])


def _gather(config: ReplayConfig, policy: Any) -> list[Frames]:
    frames = []
    chunk = policy.family == "chunk"
    for path in config.sessions:
        if Path(path).is_dir() and chunk:
            raise PlayerError(
                f"{path} is a shard: a chunk policy reads every camera, the pose and the wrench of each tick, which "
                "a shard's replay does not gather; replay the recorded sessions instead"
            )
        if Path(path).is_dir():
            for session, demo in _shard_sessions(Path(path)):
                index = np.arange(len(session.images))
                frames.append(
                    Frames(session, index, demo, session.twists["teleop"].values, run_policy(policy, session, index))
                )
            continue
        session = load_session(path)
        index, demo, teacher = teacher_frames(session)
        if len(index) == 0:
            raise PlayerError(f"{path} has no recorded (button-on) frames with a teacher twist")
        if chunk:
            frames.append(_chunk_frames(session, index, demo, teacher, policy))
        else:
            frames.append(Frames(session, index, demo, teacher, run_policy(policy, session, index)))
    return frames


def _report(
    config: ReplayConfig, frames: list[Frames], policy: Any
) -> tuple[dict[str, Any], list[npt.NDArray[np.float64]]]:
    teacher = np.concatenate([f.teacher for f in frames])
    pol = np.concatenate([f.policy for f in frames])
    errors = [frame_error(f.teacher, f.policy) for f in frames]
    sessions = []
    for f in frames:
        demos = [{"demo": int(d), **metrics(f.teacher[f.demo == d], f.policy[f.demo == d])} for d in np.unique(f.demo)]
        sessions.append(
            {
                "path": str(f.session.path),
                "session_id": f.session.session_id,
                **metrics(f.teacher, f.policy),
                "demos": demos,
            }
        )
    report = {
        "format_version": 1,
        "kind": "demotape.replay",
        "policy": _policy_entry(config, policy),
        "window_s": config.window_s,
        "frame_error": "|dv| / rms(teacher v) + |dw| / rms(teacher w), per session",
        "compared": COMPARED_CHUNK if policy.family == "chunk" else COMPARED,
        "not_compared": sorted({t for f in frames for t in sensor_topics(f.session)}),
        **metrics(teacher, pol),
        "sessions": sessions,
        "worst_windows": worst_windows(frames, errors, config.window_s, config.top),
    }
    return report, errors


def _policy_entry(config: ReplayConfig, policy: Any) -> dict[str, Any]:
    """The report's `policy`: its checkpoint, shard and epoch; a chunk policy's family, chunk and cameras too."""
    entry = {"path": str(config.policy), "shard": policy.meta.get("shard"), "epoch": policy.meta.get("epoch")}
    if policy.family == "chunk":
        entry.update(family="chunk", chunk=policy.chunk, cameras=list(policy.cameras))
    return entry


def _write_policy_mcap(path: Path, frames: list[Frames], config: ReplayConfig) -> None:
    from demotape.recorder import SessionWriter, ros2, topics

    meta = {
        "demotape.replay": {
            "format_version": "1",
            "policy": str(config.policy),
            "sources": json.dumps([str(f.session.path) for f in frames]),
        }
    }
    with SessionWriter(path, [topics.POLICY_TWIST], meta) as w:
        rows = sorted(
            (int(f.session.image_stamps[i]), tuple(float(x) for x in t))
            for f in frames
            for i, t in zip(f.frame, f.policy, strict=True)
        )
        from demotape.robot import Twist

        for stamp, twist in rows:
            w.write(topics.POLICY_TWIST.name, stamp, ros2.twist_stamped(stamp, topics.EE_FRAME, Twist(*twist)))


def replay_blueprint(chunk: bool = False) -> Any:
    """The replay layout: the six axes (policy vs teleop, units in the titles), the frame error and the worst
    windows as a table; with `chunk`, a row of a chunk policy's whole chunk per axis below."""
    import rerun.blueprint as rrb

    from .view import twist_panels

    rows = [
        rrb.Horizontal(*twist_panels("replay")),
        rrb.Horizontal(
            rrb.TimeSeriesView(name="frame error [1]", origin="replay/error"),
            rrb.TextDocumentView(name="worst windows", origin="replay/worst_table"),
        ),
    ]
    if chunk:
        rows.append(rrb.Horizontal(*chunk_panels()))
    return rrb.Blueprint(
        rrb.Vertical(*rows, row_shares=[3, 1, 1][: len(rows)]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def _worst_table(report: dict[str, Any]) -> str:
    rows = [
        f"| {n + 1} | {w['mean_error']:.2f} | {w['session_id'][:8]} | {w['demo']} "
        f"| {w['start_s']:.1f}-{w['end_s']:.1f} |"
        for n, w in enumerate(report["worst_windows"])
    ]
    head = "| # | mean error | session | demo | time [s] |\n|---|---|---|---|---|"
    return "\n".join([f"### worst {report['window_s']:g} s windows", "", head, *rows])


def _write_rrd(path: Path, frames: list[Frames], errors: list[npt.NDArray[np.float64]], report: dict[str, Any]) -> None:
    from .rr import break_gaps, new_recording, rerun
    from .view import SOURCES

    rr = rerun()
    rec = new_recording("replay", "replay")
    rec.save(str(path), default_blueprint=replay_blueprint(chunk=any(f.chunks is not None for f in frames)))
    for axis in AXES:
        for source in ("teleop", "policy"):
            rec.log(
                f"replay/{axis}/{source}",
                rr.SeriesLines(names=[source], colors=[SOURCES[source]]),
                static=True,
            )
    rec.log("replay/error", rr.SeriesLines(names=["frame error"], colors=[(90, 90, 90)]), static=True)
    for f, e in zip(frames, errors, strict=True):
        # A line joins two frames only inside one demo and within 3 frame steps: no line across a window's gap,
        # and none into another session's frames (a NaN row just before and after each session's).
        stamps, values = break_gaps(
            f.session.image_stamps[f.frame], np.column_stack([f.teacher, f.policy, e]), groups=f.demo
        )
        stamps = np.r_[stamps[0] - 1, stamps, stamps[-1] + 1]
        values = np.vstack([np.full((1, 13), np.nan), values, np.full((1, 13), np.nan)])
        times = [rr.TimeColumn("session_time", timestamp=stamps.astype("datetime64[ns]"))]
        for k, axis in enumerate(AXES):
            for source, col in (("teleop", k), ("policy", 6 + k)):
                rr.send_columns(
                    f"replay/{axis}/{source}",
                    indexes=times,
                    columns=rr.Scalars.columns(scalars=values[:, col]),
                    recording=rec,
                )
        rr.send_columns("replay/error", indexes=times, columns=rr.Scalars.columns(scalars=values[:, 12]), recording=rec)
        if f.chunks is not None:
            at = f.session.image_stamps[f.frame].astype("datetime64[ns]")
            log_chunks(rr, rec, [rr.TimeColumn("session_time", timestamp=at)], f.chunks)
    worst = report["worst_windows"]
    rec.log("replay/worst_table", rr.TextDocument(_worst_table(report), media_type=rr.MediaType.MARKDOWN), static=True)
    if worst:
        texts = [
            f"#{n + 1}: mean error {w['mean_error']:.2f}, demo {w['demo']} of {w['session_id'][:8]}, "
            f"{w['start_s']:.1f}-{w['end_s']:.1f} s"
            for n, w in enumerate(worst)
        ]
        stamps = np.array([w["start_ns"] for w in worst], dtype=np.int64)
        rr.send_columns(
            "replay/worst",
            indexes=[rr.TimeColumn("session_time", timestamp=stamps.astype("datetime64[ns]"))],
            columns=rr.TextLog.columns(text=texts, level=["WARN"] * len(texts)),
            recording=rec,
        )
    rec.flush()
    rec.disconnect()


def replay(config: ReplayConfig) -> ReplayResult:
    """Runs the policy over every recorded frame of the sessions and writes report.json, replay.rrd and
    policy.mcap into `config.out_dir` (each written under a temporary name and renamed).

    Raises:
        PlayerError: unreadable inputs or policy, or outputs that exist (without force).
    """
    from demotape.trainer import Policy, TrainerError

    out = config.out_dir
    targets = [out / "report.json", out / "replay.rrd", out / "policy.mcap"]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not config.force:
        raise PlayerError(f"{', '.join(existing)} exist; pass --force to replace")
    try:
        policy = Policy.load(config.policy)
    except TrainerError as err:
        raise PlayerError(str(err)) from err
    frames = _gather(config, policy)
    report, errors = _report(config, frames, policy)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PlayerError(f"cannot create {out}: {err.strerror}") from None
    tmp = [t.with_name(".tmp-" + t.name) for t in targets]
    for t in (*targets, *tmp):
        if config.force:
            t.unlink(missing_ok=True)
    tmp[0].write_text(json.dumps(report, indent=2) + "\n")
    _write_rrd(tmp[1], frames, errors, report)
    _write_policy_mcap(tmp[2], frames, config)
    for a, b in zip(tmp, targets, strict=True):
        os.replace(a, b)
    return ReplayResult(targets[0], targets[1], targets[2], report)
