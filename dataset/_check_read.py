"""What `check` reads of a session file or a shard: arrays in stamp order, plus what file order hid.

A session is read by `recorder.read_session` (one tolerant pass, so crashed and foreign files read too): the
camera's header stamps and bytes, the operator's twist, the flange pose, the record button and (sim) the cup,
each only as the type the format gives it; a shard's rows give the same arrays per source session. Demos and
their kept windows come from the record button through `recorder.demos` and the session's edits
(`recorder.edits`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from demotape import recorder
from demotape.recorder import RecorderError, SessionRead, topics
from demotape.recorder.config import CheckConfig
from demotape.recorder.demos import demo_at
from demotape.recorder.edits import DemoEdits, apply_edits
from demotape.recorder.writer import PART_SUFFIX
from demotape.robot import GoalSpec

from ._check_frames import frame_hash, thumbnails
from ._check_sensor_read import SENSOR_SPECS, SensorTracks, read_sensor_tracks
from ._check_stage_read import StageTrack, read_stage_track
from ._write import POSE_COLUMNS, TWIST_COLUMNS
from .errors import DatasetError
from .task import session_goal

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
# `check` reads each topic only as the type the format gives it (no alternates: a bare Twist is not a session's).
_SPECS = tuple(
    spec._replace(accepts=())
    for spec in (topics.IMAGE, topics.TELEOP_TWIST, topics.EE_POSE, topics.RECORDING, topics.TARGET_POSE)
)
_BY_TYPE = (topics.IMAGE.msgtype, topics.camera_info("any").msgtype)


class Finding(NamedTuple):
    """One thing `check` found.

    Attributes:
        check: what kind (`frozen`, `rate_sag`, `gap`, `jitter`, `stamps_backwards`, `duplicate_stamps`,
            `pairing`, `idle`, `idle_demo`, `outlier_duration`, `outlier_path`, `outlier_jerk`,
            `goal_not_reached`, `wrong_way`, `incomplete`, `no_metadata`, `no_summary`, `shard_files`; a named
            camera's `frozen`, `gap`, `rate_sag`, `camera_skew`, `camera_silent`; the wrench's `wrench_stale`,
            `wrench_saturated`, `wrench_drift`, `wrench_nonfinite`: docs/dataset.md, "Checking sensors"; a staged
            task's `stage_not_reached`, `no_stage_events`, `low_stage_success`: docs/cli.md, "demotape check").
        detail: one line for a person.
        demo: the demo it lies in (None: outside demos, or the whole input).
        start_s: where it starts, after the input's first stamp [s] (None: the whole input or demo).
        end_s: where it ends [s].
        whole_demo: it is about the demo as a whole (fixed by dropping it).
    """

    check: str
    detail: str
    demo: int | None = None
    start_s: float | None = None
    end_s: float | None = None
    whole_demo: bool = False


class Demo(NamedTuple):
    """A demo as `check` sees it: its number, its recorded [start, end) and its kept window [ns]."""

    demo: int
    start_ns: int
    end_ns: int
    kept_start_ns: int
    kept_end_ns: int


@dataclass
class CheckInput:
    """One session (a file, or one source session of a shard) in stamp order.

    Attributes:
        path: the file (a shard: the shard directory).
        kind: "session" or "shard".
        session_id: the session id (a file's name where it has none).
        t0: the first stamp [ns]; findings' seconds count from it.
        frames: image stamps [ns], sorted; `hashes` and `thumbs` (N x h x w grey, or None) alongside.
        twist_t, twist: the operator's twist stamps [ns] and values (N x 6) [m/s, rad/s].
        pose_t, pose: the flange pose stamps [ns] and values (N x 7, x y z qx qy qz qw) [m].
        target_t, target: the task's target position stamps and values (N x 3) [m], sim only
            (empty otherwise), from /world/cup_pose.
        goal: the goal test of the session's task (sim sessions), or None.
        rate_hz: the configured camera rate [Hz] (None: estimated from the stamps).
        demos: the demos the edits keep.
        frame_demo: per frame, its demo after the edits (-1: not a demo frame).
        edits: the edits applied.
        demos_recorded: how many demos the recording has.
        findings: what reading found (an incomplete file, missing metadata, stamps out of order).
        pair_twists: the twist/image pairing is checked (sessions; a shard's rows are already paired).
        recorded: every demo's [start, end) as recorded [ns], dropped ones included.
        target_yaw: the target's turn about the vertical at each `target_t` [rad], from its pose's quaternion (0 for
            an identity quaternion, what recordings without a turned target hold).
        sensors: a session's named cameras and wrench (`_check_sensor_read`), None where it has none (and for
            shards).
        stages: a staged task's session's stages per demo from its events (`_check_stage_read`); None for a task
            without stages (and for shards).
    """

    path: Path
    kind: str
    session_id: str
    t0: int
    frames: I64
    hashes: npt.NDArray[np.uint64]
    thumbs: npt.NDArray[np.uint8] | None
    twist_t: I64
    twist: F64
    pose_t: I64
    pose: F64
    target_t: I64
    target: F64
    goal: GoalSpec | None
    rate_hz: float | None
    demos: list[Demo]
    frame_demo: I64
    edits: DemoEdits = field(default_factory=DemoEdits)
    demos_recorded: int = 0
    findings: list[Finding] = field(default_factory=list)
    pair_twists: bool = True
    recorded: list[tuple[int, int]] = field(default_factory=list)
    target_yaw: F64 = field(default_factory=lambda: np.zeros(0))
    sensors: SensorTracks | None = None
    stages: StageTrack | None = None

    def seconds(self, stamp: int) -> float:
        """A stamp as seconds after the input's first [s]."""
        return (int(stamp) - self.t0) / 1e9


def _backwards(name: str, stamps: list[int], t0: int) -> list[Finding]:
    """Findings for header stamps that go backwards (or repeat, for images) in file order."""
    s = np.asarray(stamps, dtype=np.int64)
    d = np.diff(s)
    out = []
    back = np.flatnonzero(d < 0)
    if len(back):
        k = int(back[0]) + 1
        out.append(
            Finding(
                "stamps_backwards",
                f"{len(back)} {name} stamps go back in time (first by {-int(d[k - 1]) / 1e6:.1f} ms)",
                start_s=(int(s[k]) - t0) / 1e9,
                end_s=(int(s[k - 1]) - t0) / 1e9,
            )
        )
    same = np.flatnonzero(d == 0)
    if name == "image" and len(same):
        k = int(same[0]) + 1
        out.append(
            Finding(
                "duplicate_stamps",
                f"{len(same)} images repeat the stamp before them (the slicer drops them)",
                start_s=(int(s[k]) - t0) / 1e9,
            )
        )
    return out


def kept_demos(starts: I64, ends: I64, edits: DemoEdits) -> list[Demo]:
    """The demos the edits keep, each with its kept window."""
    out = []
    for d, (s, e) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        if d in edits.dropped:
            continue
        lo, hi = edits.trims.get(d, (0.0, (e - s) / 1e9))
        out.append(Demo(d, s, e, min(s + round(lo * 1e9), e), min(s + round(hi * 1e9), e)))
    return out


def _metadata_findings(rec: SessionRead, path: Path) -> list[Finding]:
    out = []
    if not rec.state.complete or path.name.endswith(PART_SUFFIX):
        out.append(
            Finding(
                "incomplete",
                f"the file does not end cleanly ({rec.state.reason}): crashed or truncated; `demotape recover` it",
            )
        )
    if topics.SESSION_METADATA not in rec.records:
        out.append(Finding("no_metadata", f"no {topics.SESSION_METADATA} metadata: not a demotape session"))
    elif topics.SUMMARY_METADATA not in rec.records:
        out.append(Finding("no_summary", f"no {topics.SUMMARY_METADATA} record: the recording crashed"))
    return out


def read_session(path: Path, config: CheckConfig) -> CheckInput:
    """Reads a session file for `check`.

    Raises:
        DatasetError: not a readable MCAP file, no camera images, or a sidecar that cannot be used.
    """
    try:
        # A corrupt message is skipped: the slicer skips it too. Images are kept by type too, for the named
        # cameras' (and how late each frame was logged); camera_info, for a camera that sends no image.
        rec = recorder.read_session(path, (*_SPECS, *SENSOR_SPECS, topics.EVENTS), by_type=_BY_TYPE)
    except RecorderError as err:
        raise DatasetError(str(err)) from err
    if not len(rec.topics[topics.IMAGE.name]):
        raise DatasetError(f"{path}: no images on {topics.IMAGE.name}: nothing to check")
    c = _session_input(path, config, rec)
    c.stages = read_stage_track(rec, rec.session, c.recorded, c.edits, str(path))
    return c


def _session_input(path: Path, config: CheckConfig, rec: SessionRead) -> CheckInput:
    t0 = rec.log_span[0] if rec.log_span is not None else 0
    read = {spec.name: rec.topics[spec.name] for spec in _SPECS}
    findings = _metadata_findings(rec, path)
    names = {topics.IMAGE.name: "image", topics.TELEOP_TWIST.name: "twist", topics.EE_POSE.name: "pose"}
    for topic, name in names.items():
        findings += _backwards(name, read[topic].file_stamps.tolist(), t0)
    image = read[topics.IMAGE.name]
    frames, images = image.stamps, image.payloads
    twist, pose, target = read[topics.TELEOP_TWIST.name], read[topics.EE_POSE.name], read[topics.TARGET_POSE.name]
    button = read[topics.RECORDING.name]
    meta = rec.session
    edits = DemoEdits()
    try:
        log = rec.edit_log()
    except RecorderError as err:
        raise DatasetError(str(err)) from err
    edits = log.state() if log is not None else edits
    # The end of the file: the last message of each topic read, in file order.
    end = max(int(frames[-1]), *(int(r.file_stamps[-1]) for r in read.values() if len(r)))
    starts, ends = rec.demo_intervals(end)
    if len(button):
        b_on = button.values[:, 0] > 0.5
        frame_demo = apply_edits(frames, demo_at(frames, button.stamps, b_on), starts, edits)
    else:
        frame_demo = np.full(len(frames), -1, dtype=np.int64)
    return CheckInput(
        path=path,
        kind="session",
        session_id=rec.session_id or path.name,
        t0=t0,
        frames=frames,
        hashes=np.array([frame_hash(b) for b in images], dtype=np.uint64),
        thumbs=thumbnails(images, config),
        twist_t=twist.stamps,
        twist=twist.values,
        pose_t=pose.stamps,
        pose=pose.values,
        target_t=target.stamps,
        target=target.values[:, :3],
        target_yaw=_yaw(target.values[:, 3:]),
        goal=session_goal(meta, str(path)),
        rate_hz=_rate(meta),
        demos=kept_demos(starts, ends, edits),
        frame_demo=frame_demo,
        edits=edits,
        demos_recorded=len(starts),
        findings=findings,
        recorded=list(zip(starts.tolist(), ends.tolist(), strict=True)),
        sensors=read_sensor_tracks(rec, config),
    )


def _yaw(quat_xyzw: F64) -> F64:
    """The turn about the vertical [rad] of each quaternion (x, y, z, w): an object standing on the table."""
    x, y, z, w = (quat_xyzw[:, k] for k in range(4))
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _rate(meta: dict[str, str]) -> float | None:
    try:
        rate = float(json.loads(meta["rates"])["camera_hz"]) if "rates" in meta else None
    except (ValueError, TypeError, KeyError):
        return None
    return rate if rate is not None and rate > 0 else None


_SHARD_TWIST = list(TWIST_COLUMNS)
_SHARD_POSE = [f"pose_{c}" for c in POSE_COLUMNS]
_SHARD_COLUMNS = ["stamp_ns", "session_id", "demo_index", "image", *_SHARD_TWIST, *_SHARD_POSE]


def read_shard(path: Path, config: CheckConfig) -> list[CheckInput]:
    """A shard's rows for `check`, one input per source session (its demos are the rows' demos).

    Raises:
        DatasetError: not a shard (a manifest that does not read); files that do not match the manifest are a
            finding, not an error.
    """
    from .shard import Shard

    shard = Shard(path)
    problems = []
    try:
        shard.verify()
    except DatasetError as err:
        problems.append(Finding("shard_files", f"files do not match the manifest: {err}"))
        return [_empty_shard_input(path, problems)]
    table = shard.table(_SHARD_COLUMNS)
    sids = np.array(table.column("session_id").to_pylist())
    stamps = table.column("stamp_ns").to_numpy().astype(np.int64)
    fps = shard.manifest.get("config", {}).get("fps")
    rate_hz = float(fps) if fps else None
    out = [
        _shard_session_input(path, config, table, stamps, np.flatnonzero(sids == sid), str(sid), problems, rate_hz)
        for sid in dict.fromkeys(sids.tolist())
    ]
    return out or [_empty_shard_input(path, problems)]


def _shard_session_input(
    path: Path,
    config: CheckConfig,
    table: pa.Table,
    stamps: I64,
    rows: I64,
    session_id: str,
    problems: list[Finding],
    rate_hz: float | None,
) -> CheckInput:
    """One source session of a shard (its `rows`, in file order; `stamps` [ns] of every row) for `check`, its
    rows put in stamp order."""
    stored = stamps[rows]
    findings = list(problems) + _backwards("image", stored.tolist(), int(stored.min()))
    rows = rows[np.argsort(stored, kind="stable")]
    t = stamps[rows]
    demo = table.column("demo_index").to_numpy()[rows].astype(np.int64)
    images = [table.column("image")[int(r)].as_py() for r in rows]
    twist = np.stack([table.column(c).to_numpy()[rows] for c in _SHARD_TWIST], axis=1).astype(np.float64)
    pose = np.stack([table.column(c).to_numpy()[rows] for c in _SHARD_POSE], axis=1).astype(np.float64)
    demos = _shard_demos(t, demo)
    return CheckInput(
        path,
        "shard",
        session_id,
        int(t[0]),
        t,
        np.array([frame_hash(b) for b in images], dtype=np.uint64),
        thumbnails(images, config),
        t,
        twist,
        t,
        pose,
        np.zeros(0, np.int64),
        np.zeros((0, 3)),
        None,
        rate_hz,
        demos,
        demo,
        demos_recorded=len(demos),
        findings=findings,
        pair_twists=False,
        recorded=[(d.start_ns, d.end_ns) for d in demos],
    )


def _shard_demos(t: I64, demo: I64) -> list[Demo]:
    """The demos of a session's shard rows (stamps `t` [ns] sorted, `demo` per row): each from its first row
    to one frame period past its last, all kept."""
    period = int(np.median(np.diff(t))) if len(t) > 1 else 0
    return [
        Demo(
            int(d),
            int(t[demo == d][0]),
            int(t[demo == d][-1]) + period,
            int(t[demo == d][0]),
            int(t[demo == d][-1]) + period,
        )
        for d in dict.fromkeys(demo.tolist())
    ]


def _empty_shard_input(path: Path, findings: list[Finding]) -> CheckInput:
    none = np.zeros(0, np.int64)
    return CheckInput(
        path,
        "shard",
        path.name,
        0,
        none,
        np.zeros(0, np.uint64),
        None,
        none,
        np.zeros((0, 6)),
        none,
        np.zeros((0, 7)),
        none,
        np.zeros((0, 3)),
        None,
        None,
        [],
        none,
        findings=findings,
        pair_twists=False,
    )
