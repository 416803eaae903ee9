"""`demotape view`: a session (and optionally a policy's outputs) logged to Rerun with a default blueprint.

Everything is logged in bulk with `send_columns` (one call per entity), so a 20-minute session saves to
.rrd in seconds. Two timelines: `session_time` (the capture stamp) and `frame` (the camera frame index).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import PlayerError
from .session import Series, SessionData

# Fixed names and colours, so every view of every session reads the same way.
SOURCES: dict[str, tuple[int, int, int]] = {
    "teleop": (31, 119, 180),
    "safety": (255, 127, 14),
    "applied": (44, 160, 44),
    "policy": (214, 39, 40),
}
AXES = {"linear": ("vx", "vy", "vz"), "angular": ("wx", "wy", "wz")}
_SHADE = (1.0, 0.7, 0.45)  # x, y, z of one source: the same hue, darker per axis


def _rr() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise PlayerError("viewing needs rerun-sdk 0.41: pip install 'rerun-sdk[catalog]==0.41.*'") from None
    return rr


def blueprint(title: str = "demotape session") -> Any:
    """The default layout: camera and 3-D world on the left; linear, angular and button plots on the right."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="camera", origin="camera"),
                rrb.Spatial3DView(name="world", origin="world"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="linear twist [m/s]", origin="twist/linear"),
                rrb.TimeSeriesView(name="angular twist [rad/s]", origin="twist/angular"),
                rrb.TimeSeriesView(name="record button", origin="recording"),
                rrb.TextLogView(name="events", origin="events"),
                row_shares=[3, 3, 1, 1],
            ),
            column_shares=[1, 1],
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )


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
        colour = SOURCES.get(source, (128, 128, 128))
        for group, names in AXES.items():
            path = f"twist/{group}/{source}"
            cols = series.values[:, :3] if group == "linear" else series.values[:, 3:]
            shades = [[int(c * s) for c in colour] for s in _SHADE]
            rec.log(path, rr.SeriesLines(names=[f"{source} {n}" for n in names], colors=shades), static=True)
            rr.send_columns(
                path,
                indexes=_times(rr, session, series.stamps),
                columns=rr.Scalars.columns(scalars=cols),
                recording=rec,
            )


def _log_camera(rr: Any, rec: Any, session: SessionData) -> None:
    rr.send_columns(
        "camera/image",
        indexes=_times(rr, session, session.image_stamps),
        columns=rr.EncodedImage.columns(blob=session.images, media_type=["image/jpeg"] * len(session.images)),
        recording=rec,
    )


def _log_world(rr: Any, rec: Any, session: SessionData) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if session.ee_pose is not None:
        p = session.ee_pose
        rec.log(
            "world/ee_trajectory", rr.LineStrips3D([p.values[:, :3]], radii=0.002, colors=[(90, 90, 90)]), static=True
        )
        rr.send_columns(
            "world/ee",
            indexes=_times(rr, session, p.stamps),
            columns=rr.Transform3D.columns(translation=p.values[:, :3], quaternion=p.values[:, 3:7]),
            recording=rec,
        )
        rec.log(
            "world/ee/axes",
            rr.Arrows3D(vectors=np.eye(3) * 0.08, colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)]),
            static=True,
        )
    if session.cup is not None:
        from demotape.robot._mjcf import CUP_HEIGHT_M, CUP_RADIUS_M

        c = session.cup
        rr.send_columns(
            "world/cup",
            indexes=_times(rr, session, c.stamps),
            columns=rr.Transform3D.columns(translation=c.values),
            recording=rec,
        )
        rec.log(
            "world/cup/body",
            rr.Cylinders3D(
                lengths=[CUP_HEIGHT_M], radii=[CUP_RADIUS_M], centers=[[0, 0, CUP_HEIGHT_M / 2]], colors=[(217, 31, 26)]
            ),
            static=True,
        )
    workspace = session.metadata.get("safety_workspace")
    if isinstance(workspace, dict):
        _log_workspace(rr, rec, workspace)


def _log_workspace(rr: Any, rec: Any, ws: dict[str, Any]) -> None:
    """The safety volumes as translucent wireframes: spheres, cylinders, and planes as 1.6 m squares."""
    colour = (120, 200, 255, 80)
    spheres = ws.get("sphere", [])
    if spheres:
        rec.log(
            "world/workspace/spheres",
            rr.Ellipsoids3D(
                centers=[s["center"] for s in spheres],
                radii=[s["radius"] for s in spheres],
                colors=[colour],
                fill_mode="majorwireframe",
            ),
            static=True,
        )
    cylinders = ws.get("cylinder", [])
    if cylinders:
        quats = [_quat_z_to(np.asarray(c.get("axis", [0, 0, 1]), dtype=float)) for c in cylinders]
        rec.log(
            "world/workspace/cylinders",
            rr.Cylinders3D(
                centers=[c["center"] for c in cylinders],
                lengths=[2 * c["half_length"] for c in cylinders],
                radii=[c["radius"] for c in cylinders],
                quaternions=quats,
                colors=[colour],
                fill_mode="majorwireframe",
            ),
            static=True,
        )
    planes = ws.get("plane", [])
    if planes:
        quats = [_quat_z_to(np.asarray(p["normal"], dtype=float)) for p in planes]
        rec.log(
            "world/workspace/planes",
            rr.Boxes3D(
                centers=[p["point"] for p in planes],
                half_sizes=[[0.8, 0.8, 0.0005]] * len(planes),
                quaternions=quats,
                colors=[colour],
                fill_mode="majorwireframe",
            ),
            static=True,
        )


def _quat_z_to(axis: npt.NDArray[np.float64]) -> list[float]:
    """Quaternion (x, y, z, w) turning +z onto `axis`."""
    a = axis / np.linalg.norm(axis)
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, a))
    if c < -0.999999:
        return [1.0, 0.0, 0.0, 0.0]
    v = np.cross(z, a)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()


def _log_button(rr: Any, rec: Any, session: SessionData) -> None:
    if session.button is None:
        return
    b = session.button
    rec.log("recording", rr.SeriesLines(names=["record button"], colors=[(120, 120, 120)]), static=True)
    rr.send_columns(
        "recording",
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
    if texts:
        rr.send_columns(
            "events",
            indexes=_times(rr, session, np.array(stamps, dtype=np.int64)),
            columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)),
            recording=rec,
        )
    outcome = session.summary.get("outcome")
    if outcome is not None:
        rec.log("events/outcome", rr.TextLog(f"trial outcome: {outcome}", level="INFO"), static=True)


def log_session(rec: Any, session: SessionData, policy_twists: npt.NDArray[np.float64] | None = None) -> None:
    """Logs a session (and a policy's twist per camera frame, if given) into a Rerun recording."""
    rr = _rr()
    twists = dict(session.twists)
    if policy_twists is not None:
        twists["policy"] = Series(session.image_stamps, np.asarray(policy_twists, dtype=np.float64))
    _log_camera(rr, rec, session)
    _log_twists(rr, rec, session, twists)
    _log_world(rr, rec, session)
    _log_button(rr, rec, session)


def new_recording(name: str, recording_id: str | None = None) -> Any:
    """A Rerun recording stream that does not touch the global one."""
    rr = _rr()
    return rr.RecordingStream("demotape", recording_id=recording_id or name)


def view(
    session_path: str | Path,
    policy_path: str | Path | None = None,
    save: str | Path | None = None,
    spawn: bool = False,
    serve: bool = False,
) -> Path | None:
    """Logs a session to Rerun: saved to `save` (.rrd), or a spawned viewer, or a gRPC server.

    Returns:
        The .rrd path when saving.

    Raises:
        PlayerError: an unreadable session or policy, or an output that exists.
    """
    from .session import load_session, run_policy

    out = None if save is None else Path(save)
    if out is not None and out.exists():
        raise PlayerError(f"{out} exists; choose another name or delete it")
    if out is not None and not out.parent.is_dir():
        raise PlayerError(f"cannot write {out}: {out.parent} is not a directory")
    session = load_session(session_path)
    policy_twists = None
    if policy_path is not None:
        from demotape.trainer import Policy, TrainerError

        try:
            policy = Policy.load(policy_path)
        except TrainerError as err:
            raise PlayerError(str(err)) from None
        policy_twists = run_policy(policy, session)
    rec = new_recording(session.path.stem, session.session_id)
    bp = blueprint()
    if out is None:
        if spawn:
            rec.spawn(default_blueprint=bp)
        elif serve:
            print(rec.serve_grpc(default_blueprint=bp))
        log_session(rec, session, policy_twists)
        rec.flush()
        return None
    tmp = out.with_name(out.name + ".part")
    try:
        try:
            rec.save(str(tmp), default_blueprint=bp)
        except RuntimeError as err:  # rerun reports I/O failures as RuntimeError
            raise PlayerError(f"cannot write {out}: {err}") from None
        log_session(rec, session, policy_twists)
        rec.flush()
        rec.disconnect()
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(out)
    return out
