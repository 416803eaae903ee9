"""`demotape view SESSION.mcap`: a session (and optionally a policy's outputs) logged to Rerun with a default
blueprint. (A deploy run's or a study's directory is the lab's view: `demotape.lab.view`.)

A session is logged in bulk with `send_columns` (one call per entity), so a 20-minute session saves to .rrd
in seconds. Two timelines: `session_time` (the capture stamp) and `frame` (the camera frame index). A live
logger (teleop in progress) logs the same entities row by row with `log_static` and `log_tick`, and shows
them with `session_blueprint()`; docs/player.md lists the entity paths.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from demotape.robot import TWIST_AXES

from . import scene
from ._chunks import log_chunks, policy_chunks
from .errors import PlayerError
from .rr import break_gaps, new_recording, rerun, save_rrd, show
from .sensors import GRIPPER_COMMAND, Layout, layout, log_sensors
from .session import Series, SessionData

# Fixed names and colours (and line widths: the applied twist is drawn wide and pale under the others, which it
# mostly equals), so every view of every session reads the same way.
SOURCES: dict[str, tuple[int, int, int]] = {
    "teleop": (31, 119, 180),
    "safety": (255, 127, 14),
    "applied": (44, 160, 44),
    "policy": (214, 39, 40),
}
# Opacity and width [px] per source; the colour is always SOURCES' (one table, so the two cannot drift apart).
_STYLE: dict[str, tuple[int, float]] = {
    "applied": (100, 3.0),
    "teleop": (255, 1.5),
    "policy": (255, 1.5),
    "safety": (255, 1.0),
}
UNITS = dict(zip(TWIST_AXES, 3 * ("m/s",) + 3 * ("rad/s",), strict=True))
EVENTS = "events"
LEARN, ADVICE = "learn/curve", "learn/advice"  # a live view beside --learn
BUTTON = "recording"
POLICY_GRIPPER = f"{GRIPPER_COMMAND}/policy"  # under the recorded command: the same plot shows both


def twist_path(axis: str, source: str) -> str:
    """The entity of one twist component of one source, e.g. twist/vx/teleop."""
    return f"twist/{axis}/{source}"


def twist_panels(prefix: str = "twist") -> list[Any]:
    """Two columns of per-axis plots (linear left, angular right), units in the titles."""
    import rerun.blueprint as rrb

    def panel(axis: str) -> Any:
        return rrb.TimeSeriesView(
            name=f"{axis} [{UNITS[axis]}]",
            origin=f"{prefix}/{axis}",
            plot_legend=rrb.PlotLegend(corner="LeftTop", visible=True),
        )

    return [rrb.Vertical(*[panel(a) for a in TWIST_AXES[:3]]), rrb.Vertical(*[panel(a) for a in TWIST_AXES[3:]])]


def session_blueprint(
    learning: bool = False,
    sensors: Layout | None = None,
    tab: str = "twist",
    eye: Any | None = None,
    hidden: tuple[str, ...] = (),
) -> Any:
    """The session layout: the camera and the 3-D world (arm, camera frustum, cup, workspace) on the left; the
    six twist axes, the record button and the demo events on the right; with `learning` (a live view beside
    `--learn`), the learner's curve (validation loss, success and its interval per checkpoint) and its advice
    below them.

    With `sensors` (a session with more cameras, a wrench or a gripper: `sensors.layout`) every camera's image
    is above the 3-D world, the wrench's six plots are a tab beside the twist's (`tab` says which is shown
    first: "twist" or "wrench") and the gripper's command and opening stand beside the record button. `eye`: the
    3-D view's starting eye (`scene.eye`; by default in front of the arm); `hidden`: entities (with what is
    under them) the 3-D view leaves out."""
    import rerun.blueprint as rrb

    from .sensors import panels

    cameras, wrench, gripper = panels(sensors or Layout())
    plots: Any = rrb.Horizontal(*twist_panels())
    if wrench:  # the twist and the wrench as two tabs of the same place (`tab` first)
        twist = rrb.Horizontal(*twist_panels(), name="twist [m/s, rad/s]")
        plots = rrb.Tabs(twist, rrb.Horizontal(*wrench, name="wrench [N, N m]"), active_tab=int(tab == "wrench"))
    rows = [
        plots,
        rrb.Horizontal(
            rrb.TimeSeriesView(name="record button", origin=BUTTON),
            *gripper,
            rrb.TextLogView(name="events", origin=EVENTS),
        ),
    ]
    if learning:  # a row of its own: the advice's reason is a long line
        curve = rrb.TimeSeriesView(name="learning curve", origin=LEARN)
        rows.append(rrb.Horizontal(curve, rrb.TextLogView(name="advice", origin=ADVICE), column_shares=[1, 2]))
    wrist = rrb.Spatial2DView(name="camera" if not cameras else "wrist camera", origin=scene.CAMERA)
    contents: Any = ["$origin/**", *(f"- {path}/**" for path in hidden)] if hidden else "$origin/**"  # the default
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Horizontal(wrist, *cameras) if cameras else wrist,
                rrb.Spatial3DView(name="world", origin=scene.WORLD, contents=contents, eye_controls=eye or scene.eye()),
                row_shares=[2, 3],
            ),
            rrb.Vertical(*rows, row_shares=[5, 2, 2][: len(rows)]),
            column_shares=[2, 3],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def blueprint(title: str = "demotape session") -> Any:
    """The session layout (the first API's name; the title is no longer used): see `session_blueprint`."""
    return session_blueprint()


# The first API's names, kept so callers written against it (player/live.py of issue #12) still import;
# new code logs through log_static / log_tick, whose entity paths the session blueprint shows.
AXES = {"linear": TWIST_AXES[:3], "angular": TWIST_AXES[3:]}
_rr = rerun
_log_workspace = scene.log_workspace


def log_static(rec: Any, metadata: dict[str, Any], image_size: tuple[int, int], arm: bool = True) -> None:
    """What does not change over a session: series styles, the world frame, the workspace, the task's objects
    (the session's `task_spec`; the cup for sessions without one), the arm's geoms and the camera.

    Args:
        rec: the recording stream.
        metadata: the session's `demotape.session` record ({} for foreign files).
        image_size: (width, height) of the camera images [px].
        arm: draw the arm (a session without joint states has none to place).

    Raises:
        PlayerError: the session's stored task is not a usable task.
    """
    rr = rerun()
    for axis in TWIST_AXES:
        for source, (alpha, width) in _STYLE.items():
            colour = (*SOURCES[source], alpha)
            rec.log(
                twist_path(axis, source), rr.SeriesLines(names=[source], colors=[colour], widths=[width]), static=True
            )
    rec.log(BUTTON, rr.SeriesLines(names=["record button"], colors=[(120, 120, 120)]), static=True)
    rec.log(scene.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    fovy = float(metadata.get("camera_fovy_deg", 60.0))
    scene.log_camera_static(rr, rec, image_size[0], image_size[1], fovy)
    scene.log_task_static(rr, rec, scene.session_task(metadata))
    if arm:
        scene.log_arm_static(rr, rec)
    workspace = metadata.get("safety_workspace")
    if isinstance(workspace, dict):
        scene.log_workspace(rr, rec, workspace)


def log_tick(
    rec: Any,
    stamp_ns: int,
    frame: int,
    *,
    image_jpeg: bytes | None = None,
    twists: dict[str, npt.ArrayLike] | None = None,
    ee_pose: npt.ArrayLike | None = None,
    joints: npt.ArrayLike | None = None,
    target: npt.ArrayLike | None = None,
    recording: bool | None = None,
) -> None:
    """One tick row by row, on the same entities as `log_session` (for a live view).

    Args:
        stamp_ns: the tick's capture time [ns, session clock].
        frame: the camera frame index.
        image_jpeg: the camera frame's JPEG bytes.
        twists: source (teleop, safety, applied, policy) -> (vx, vy, vz, wx, wy, wz) [m/s, rad/s], ee frame.
        ee_pose: flange (x, y, z, qx, qy, qz, qw), base frame.
        joints: the six joint positions [rad].
        target: the task's target: its base centre (x, y, z) [m], optionally followed by its
            orientation (qx, qy, qz, qw).
        recording: the record button.
    """
    rr = rerun()
    rec.set_time("session_time", timestamp=np.datetime64(int(stamp_ns), "ns"))
    rec.set_time("frame", sequence=int(frame))
    if image_jpeg is not None:
        rec.log(scene.IMAGE, rr.EncodedImage(contents=image_jpeg, media_type="image/jpeg"))
    for source, twist in (twists or {}).items():
        for axis, value in zip(TWIST_AXES, np.asarray(twist, dtype=np.float64), strict=True):
            rec.log(twist_path(axis, source), rr.Scalars(float(value)))
    if ee_pose is not None:
        p = np.asarray(ee_pose, dtype=np.float64)
        rec.log(scene.EE, rr.Transform3D(translation=p[:3], quaternion=p[3:7]))
    if joints is not None:
        for body, (t, q) in scene.arm_transforms(np.asarray(joints, dtype=np.float64)[None]).items():
            rec.log(scene.arm_path(body), rr.Transform3D(translation=t[0], quaternion=q[0]))
    if target is not None:
        c = np.asarray(target, dtype=np.float64)
        rec.log(scene.TARGET, rr.Transform3D(translation=c[:3], quaternion=c[3:7] if len(c) == 7 else None))
    if recording is not None:
        rec.log(BUTTON, rr.Scalars(float(recording)))


def _frames_of(session: SessionData, stamps: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """The camera frame in force at each stamp (0 before the first)."""
    return np.maximum(np.searchsorted(session.image_stamps, stamps, side="right") - 1, 0)


def _times(rr: Any, session: SessionData, stamps: npt.NDArray[np.int64]) -> list[Any]:
    return [
        rr.TimeColumn("session_time", timestamp=stamps.astype("datetime64[ns]")),
        rr.TimeColumn("frame", sequence=_frames_of(session, stamps)),
    ]


def _log_twists(rr: Any, rec: Any, session: SessionData, twists: dict[str, Series]) -> None:
    for source, series in twists.items():
        if source not in _STYLE:
            colour = SOURCES.get(source, (128, 128, 128))
            for axis in TWIST_AXES:
                rec.log(twist_path(axis, source), rr.SeriesLines(names=[source], colors=[colour]), static=True)
        stamps, values = break_gaps(series.stamps, series.values)
        times = _times(rr, session, stamps)
        for k, axis in enumerate(TWIST_AXES):
            rr.send_columns(
                twist_path(axis, source), indexes=times, columns=rr.Scalars.columns(scalars=values[:, k]), recording=rec
            )


def _log_policy_gripper(rr: Any, rec: Any, session: SessionData, command: npt.NDArray[np.float64]) -> None:
    """A gripper policy's command per camera frame, in the gripper command's plot beside the recorded one."""
    rec.log(POLICY_GRIPPER, rr.SeriesLines(names=["policy"], colors=[SOURCES["policy"]]), static=True)
    columns = rr.Scalars.columns(scalars=command)
    rr.send_columns(POLICY_GRIPPER, indexes=_times(rr, session, session.image_stamps), columns=columns, recording=rec)


def _log_world(rr: Any, rec: Any, session: SessionData, arm: bool) -> None:
    rr.send_columns(
        scene.IMAGE,
        indexes=_times(rr, session, session.image_stamps),
        columns=rr.EncodedImage.columns(blob=session.images, media_type=["image/jpeg"] * len(session.images)),
        recording=rec,
    )
    if session.ee_pose is not None:
        p = session.ee_pose
        rec.log(
            f"{scene.WORLD}/ee_trajectory",
            rr.LineStrips3D([p.values[:, :3]], radii=0.002, colors=[(90, 90, 90)]),
            static=True,
        )
        rr.send_columns(
            scene.EE,
            indexes=_times(rr, session, p.stamps),
            columns=rr.Transform3D.columns(translation=p.values[:, :3], quaternion=p.values[:, 3:7]),
            recording=rec,
        )
    if arm and session.joints is not None:
        times = _times(rr, session, session.joints.stamps)
        for body, (t, q) in scene.arm_transforms(session.joints.values).items():
            rr.send_columns(
                scene.arm_path(body),
                indexes=times,
                columns=rr.Transform3D.columns(translation=t, quaternion=q),
                recording=rec,
            )
    if session.target is not None:
        c = session.target
        quat = session.target_quat.values if session.target_quat is not None else None
        rr.send_columns(
            scene.TARGET,
            indexes=_times(rr, session, c.stamps),
            columns=rr.Transform3D.columns(translation=c.values, quaternion=quat),
            recording=rec,
        )


def _log_button(rr: Any, rec: Any, session: SessionData) -> None:
    if session.button is None:
        return
    b = session.button
    rr.send_columns(
        BUTTON,
        indexes=_times(rr, session, b.stamps),
        columns=rr.Scalars.columns(scalars=b.values[:, 0]),
        recording=rec,
    )
    demo = session.demo_index()
    edges = np.flatnonzero(np.diff(np.r_[-1, demo]) != 0)
    texts, stamps = [], []
    for i in edges:
        if demo[i] >= 0:
            texts.append(f"demo {demo[i]} starts")
        elif i > 0:
            texts.append(f"demo {demo[i - 1]} ends")
        else:
            continue
        stamps.append(session.image_stamps[i])
    _edit_texts(session, texts, stamps)
    if texts:
        order = np.argsort(np.array(stamps, dtype=np.int64), kind="stable")
        texts, stamps = [texts[i] for i in order], [stamps[i] for i in order]
        rr.send_columns(
            EVENTS,
            indexes=_times(rr, session, np.array(stamps, dtype=np.int64)),
            columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)),
            recording=rec,
        )
    outcome = session.summary.get("outcome")
    if outcome is not None:
        rec.log(f"{EVENTS}/outcome", rr.TextLog(f"trial outcome: {outcome}", level="INFO"), static=True)


def _edit_texts(session: SessionData, texts: list[str], stamps: list[int]) -> None:
    """One line per edited demo at its start: dropped, or trimmed to its kept window (the edits' sidecar)."""
    starts, _ = session.demo_intervals()
    for d in sorted(session.edits.dropped):
        if d < len(starts):
            texts.append(f"demo {d} dropped (edits)")
            stamps.append(int(starts[d]))
    for d, (lo, hi) in sorted(session.edits.trims.items()):
        if d < len(starts) and d not in session.edits.dropped:
            texts.append(f"demo {d} trimmed to {lo:g}-{hi:g} s (edits)")
            stamps.append(int(starts[d]))


def _image_size(session: SessionData) -> tuple[int, int]:
    """(width, height) [px] from the metadata, else from the first frame."""
    meta = session.metadata
    if "camera_width" in meta and "camera_height" in meta:
        return int(meta["camera_width"]), int(meta["camera_height"])
    from .session import decode_rgb

    h, w = decode_rgb(session.images[:1])[0].shape[:2]
    return w, h


def log_session(
    rec: Any,
    session: SessionData,
    policy_out: npt.NDArray[np.float64] | None = None,
    arm: bool = True,
    chunks: npt.NDArray[np.float64] | None = None,
) -> None:
    """Logs a session (and a policy's output per camera frame, if given) into a Rerun recording.

    Args:
        rec: the recording stream.
        session: the session.
        policy_out: N x 6 (the twist) or N x 7 (and the gripper command), one per camera frame
            (`session.policy_outputs`): the twist beside the teacher's in the twist plots, a gripper command
            beside the recorded one in the gripper's (`POLICY_GRIPPER`).
        arm: draw the arm from the joint states (when the session has them).
        chunks: a chunk policy's whole chunk per camera frame, N x K x A (`_chunks.policy_chunks`; its first
            action is `policy_out`), logged under `_chunks.CHUNK`.
    """
    rr = rerun()
    twists = dict(session.twists)
    if policy_out is not None:
        twists["policy"] = Series(session.image_stamps, np.asarray(policy_out[:, :6], dtype=np.float64))
    log_static(rec, session.metadata, _image_size(session), arm=arm and session.joints is not None)
    _log_world(rr, rec, session, arm)
    _log_twists(rr, rec, session, twists)
    _log_button(rr, rec, session)
    log_sensors(rr, rec, session, lambda stamps: _times(rr, session, stamps))
    if policy_out is not None and policy_out.shape[1] > 6:
        _log_policy_gripper(rr, rec, session, policy_out[:, 6])
    if chunks is not None:
        log_chunks(rr, rec, _times(rr, session, session.image_stamps), chunks)


def view(
    path: str | Path,
    policy_path: str | Path | None = None,
    save: str | Path | None = None,
    spawn: bool = False,
    serve: bool = False,
    arm: bool = True,
) -> Path | None:
    """Logs a session to Rerun: saved to `save` (.rrd), or a spawned viewer, or a gRPC server.

    Args:
        path: a session MCAP.
        policy_path: a checkpoint whose twist is shown per frame (sessions only; a chunk policy's whole chunk too,
            under `policy/chunk/AXIS`).
        save: the .rrd to write.
        spawn: open a viewer instead.
        serve: serve over gRPC instead.
        arm: draw the arm from the joint states (sessions; off only to measure what it costs).

    Returns:
        The .rrd path when saving.

    Raises:
        PlayerError: an unreadable input or policy, or an output that exists.
    """
    out = None if save is None else Path(save)
    if Path(path).is_dir():
        raise PlayerError(
            f"{path} is a directory: a deploy run's or a study's view is the lab's, demotape.lab.view "
            "(the `demotape view` command takes either)"
        )
    from .session import load_session, policy_outputs

    if out is not None and out.exists():  # before the (slow) reading and policy run
        raise PlayerError(f"{out} exists; choose another name or delete it")
    session = load_session(path, joints=arm)
    policy_out = chunks = None
    if policy_path is not None:
        from demotape.trainer import Policy, TrainerError

        try:
            policy = Policy.load(policy_path)
        except TrainerError as err:
            raise PlayerError(str(err)) from err
        if policy.family == "chunk":
            chunks = policy_chunks(policy, session)
            policy_out = chunks[:, 0]
        else:
            policy_out = policy_outputs(policy, session)
    rec = new_recording("session", session.session_id)
    bp = session_blueprint(sensors=layout(session))

    def fill() -> None:
        log_session(rec, session, policy_out, arm=arm, chunks=chunks)

    if out is None:
        show(rec, bp, fill, spawn, serve)
        return None
    return save_rrd(out, rec, bp, fill)
