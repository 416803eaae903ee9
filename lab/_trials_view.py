"""`demotape view DIR` of a deploy run (report.json and its trial MCAPs) or of a study (results.json).

A deploy run: every trial's flange path in one 3-D scene, green for a success and red for a failure, with a
moving marker per trial on the `trial_time` timeline (seconds since the trial's start), the task's objects
(from the trials' `task_spec`; the cup for sessions without one) and the goal region (the standoff range along
the goal's view, as wide as its offset tolerance), each trial's offset from the goal's line of sight over trial
time, and a table of the trials, failures first; under conditions (`deploy --conditions`), the camera's first
frame of each condition beside them, which shows a person what each condition looked like. A study: its
success-vs-minutes plot and results.md, and per shard (a tab each) its trials from every seed in the same way.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from demotape.player.rr import new_recording, rerun, save_rrd, show
from demotape.player.scene import eye, log_object_parts, object_path, quat_z_to, yaw_quat

from .errors import LabError

if TYPE_CHECKING:
    from demotape.robot.task.load import Task

OUTCOME_COLOURS = {True: (44, 160, 44), False: (214, 39, 40)}


class Trial(NamedTuple):
    """One trial of a deploy report with its flange path (stamps [ns], positions N x 3 [m], base frame), its
    session's task, where its target stood (the first /world/cup_pose: base centre [m], yaw [rad]; None
    where the session has none) and its session file as found."""

    label: str
    row: dict[str, Any]
    stamps: npt.NDArray[np.int64]
    positions: npt.NDArray[np.float64]
    task: Task | None = None
    target: tuple[npt.NDArray[np.float64], float] | None = None
    path: Path | None = None


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise LabError(f"cannot read {path}: {err}") from None
    if not isinstance(data, dict):
        raise LabError(f"{path} is not a JSON object")
    return data


def _read_trial(path: Path, tasks: dict[str, Task]) -> tuple[Any, Any, Task, Any]:
    """A deploy session's flange positions (/robot/ee_pose), its task (`tasks` caches them by spec) and the
    first pose of its target (/world/cup_pose)."""
    from demotape.dataset import DatasetError, session_task
    from demotape.recorder import RecorderError, read_session, topics

    try:
        rec = read_session(path, (topics.EE_POSE, topics.TARGET_POSE), bad="raise")
        meta = rec.session
        key = meta.get("task_spec", "")
        if key not in tasks:
            tasks[key] = session_task(meta, str(path))
    except (RecorderError, DatasetError) as err:
        raise LabError(str(err)) from err
    pose, placed = rec.topics[topics.EE_POSE.name], rec.topics[topics.TARGET_POSE.name]
    target = None
    if len(placed):
        x, y, z, w = placed.values[0, 3:]
        yaw = float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
        target = (placed.values[0, :3].copy(), yaw)
    return pose.stamps, pose.values[:, :3], tasks[key], target


def load_trials(folder: Path) -> tuple[dict[str, Any], list[Trial]]:
    """A deploy run's report and its trials (each MCAP found where the report says, or beside the report).

    Raises:
        LabError: no deploy report in `folder`, or a trial's MCAP missing.
    """
    report = _read_json(folder / "report.json")
    if report.get("kind") != "demotape.deploy":
        raise LabError(f"{folder / 'report.json'} is not a deploy report (kind {report.get('kind')!r})")
    trials = []
    tasks: dict[str, Task] = {}
    for row in report.get("trials", []):
        path = Path(row["path"])
        if not path.is_file():
            path = folder / path.name  # the run was moved or copied
        if not path.is_file():
            raise LabError(f"trial {row['pose']} #{row['trial']}: no {Path(row['path']).name} in {folder}")
        stamps, positions, task, target = _read_trial(path, tasks)
        label = f"{row['pose']}-{row['trial']}"
        if row.get("condition"):  # deploy --conditions: the same pose and trial under each condition
            label = f"{row['condition']}/{label}"
        trials.append(Trial(label, row, stamps, positions, task, target, path))
    return report, trials


def _fmt(value: float | None, scale: float = 1.0, digits: int = 1) -> str:
    return "-" if value is None else f"{value * scale:.{digits}f}"


def trials_table(trials: list[Trial], title: str) -> str:
    """A markdown table of the trials, failures first (the furthest from the goal on top)."""
    ordered = sorted(trials, key=lambda t: (t.row["success"], -float(t.row["final_offset_m"])))
    ok = sum(t.row["success"] for t in trials)
    times = [t.row["time_to_goal_s"] for t in trials if t.row["time_to_goal_s"] is not None]
    mean = f"; mean time to goal {np.mean(times):.1f} s" if times else ""
    lines = [
        f"### {title}",
        "",
        f"{ok} of {len(trials)} trials reached the goal{mean}.",
        "",
        "| trial | outcome | final offset [cm] | final tilt [deg] | time to goal [s] | ticks |",
        "|---|---|---|---|---|---|",
    ]
    for t in ordered:
        r = t.row
        outcome = "success" if r["success"] else "**FAILURE**"
        lines.append(
            f"| {t.label} | {outcome} | {_fmt(r['final_offset_m'], 100)} | {_fmt(r['final_tilt_deg'])} "
            f"| {_fmt(r['time_to_goal_s'])} | {r['steps']} |"
        )
    return "\n".join(lines)


class TrialScene(NamedTuple):
    """What a deploy run's trials ran against: the task and where its target stood (base centre [m], yaw [rad])."""

    task: Task
    position: npt.NDArray[np.float64]
    yaw: float

    def offset_m(self, positions: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Each position's distance from the goal's line of sight [m] (the cup task: from the cup's axis)."""
        frame = self.task.goal.frame(self.position, self.yaw)
        d = positions - frame.point
        return np.asarray(np.hypot(d @ frame.u, d @ frame.v))


def _scene(report: dict[str, Any], trials: list[Trial]) -> TrialScene:
    """The first trial's task and target pose; for runs without them, the cup task at the report's cup_xy."""
    from demotape.dataset import session_task

    first = next((t.task for t in trials if t.task is not None), None)
    task = first if first is not None else session_task({})  # no trials: the cup task
    placed = next((t.target for t in trials if t.target is not None), None)
    if placed is not None:
        return TrialScene(task, placed[0], placed[1])
    x, y = report.get("config", {}).get("cup_xy") or task.target.position
    return TrialScene(task, np.array([float(x), float(y), 0.0]), float(np.radians(task.target.yaw_deg)))


def _log_scene(rr: Any, rec: Any, root: str, scene: TrialScene) -> None:
    """The world frame, the task's objects and the goal region: a translucent cylinder along the goal's view
    over its standoff range, as wide as its offset tolerance (and, where the yaw matters, the goal's camera x)."""
    task, goal = scene.task, scene.task.goal
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for obj in task.objects:
        path = object_path(task, obj, root)
        log_object_parts(rr, rec, path, obj)
        if obj.name == task.goal.target:
            where, yaw = scene.position, scene.yaw
        else:
            where, yaw = np.array([*obj.position, 0.0]), float(np.radians(obj.yaw_deg))
        rec.log(path, rr.Transform3D(translation=where, quaternion=yaw_quat(yaw)), static=True)
    frame = goal.frame(scene.position, scene.yaw)
    lo, hi = goal.min_standoff_m, goal.max_standoff_m
    rec.log(
        f"{root}/goal",
        rr.Cylinders3D(
            lengths=[hi - lo],
            radii=[goal.max_offset_m],
            centers=[frame.point + frame.up * (lo + hi) / 2],
            quaternions=[quat_z_to(frame.up)],
            colors=[(250, 220, 60, 160)],
            fill_mode="majorwireframe",
        ),
        static=True,
    )
    if frame.yaw_ref is not None:
        aim = goal.aim(scene.position, scene.yaw)
        rec.log(
            f"{root}/goal/yaw",
            rr.Arrows3D(origins=[aim], vectors=[0.08 * frame.yaw_ref], colors=[(250, 220, 60)]),
            static=True,
        )


def log_trials(rr: Any, rec: Any, root: str, trials: list[Trial], scene: TrialScene) -> None:
    """Each trial's path (static), a marker moving along it and its offset from the goal's line of sight on
    trial_time."""
    for t in trials:
        colour = OUTCOME_COLOURS[bool(t.row["success"])]
        path = f"{root}/world/trials/{t.label}"
        rec.log(path, rr.LineStrips3D([t.positions], radii=0.0015, colors=[colour]), static=True)
        rec.log(
            f"{path}/start",
            rr.Points3D([t.positions[0]], radii=0.006, colors=[colour], labels=[t.label], show_labels=False),
            static=True,
        )
        seconds = (t.stamps - t.stamps[0]) / 1e9
        times = [rr.TimeColumn("trial_time", duration=seconds)]
        rr.send_columns(f"{path}/now", indexes=times, columns=rr.Points3D.columns(positions=t.positions), recording=rec)
        rec.log(f"{path}/now", rr.Points3D.from_fields(radii=0.01, colors=[colour]), static=True)
        offset = scene.offset_m(t.positions) * 100
        rec.log(f"{root}/offset/{t.label}", rr.SeriesLines(names=[t.label], colors=[colour]), static=True)
        rr.send_columns(
            f"{root}/offset/{t.label}", indexes=times, columns=rr.Scalars.columns(scalars=offset), recording=rec
        )
    if trials:
        end = max(float((t.stamps[-1] - t.stamps[0]) / 1e9) for t in trials)
        limit = scene.task.goal.max_offset_m * 100
        rec.log(
            f"{root}/offset/goal", rr.SeriesLines(names=[f"goal {limit:g} cm"], colors=[(250, 220, 60)]), static=True
        )
        rr.send_columns(
            f"{root}/offset/goal",
            indexes=[rr.TimeColumn("trial_time", duration=[0.0, end])],
            columns=rr.Scalars.columns(scalars=[limit] * 2),
            recording=rec,
        )


def _first_frame(path: Path) -> bytes | None:
    """A session's first camera frame by stamp, its JPEG bytes as recorded (None where it has none; a frame that
    does not decode is skipped)."""
    from demotape.recorder import RecorderError, read_session, topics

    try:
        images = read_session(path, (topics.IMAGE,)).topics[topics.IMAGE.name]
    except RecorderError as err:
        raise LabError(str(err)) from err
    return images.payloads[0] if len(images) else None


def _log_condition_frames(rr: Any, rec: Any, root: str, report: dict[str, Any], trials: list[Trial]) -> None:
    """The first frame of each condition's first trial, at ROOT/conditions/NAME."""
    for c in report.get("conditions", []):
        first = next((t for t in trials if t.row.get("condition") == c["condition"]), None)
        jpeg = None if first is None or first.path is None else _first_frame(first.path)
        if jpeg is not None:
            image = rr.EncodedImage(contents=jpeg, media_type="image/jpeg")
            rec.log(f"{root}/conditions/{c['condition']}", image, static=True)


def _deploy_views(root: str, title: str, report: dict[str, Any]) -> Any:
    """The trials' views; under conditions, above a grid of each condition's first frame (named by what it
    changes)."""
    import rerun.blueprint as rrb

    trials = _trials_views(root, title)
    if not report.get("conditions"):
        return trials
    frames = rrb.Grid(
        *(
            rrb.Spatial2DView(
                name=f"{c['condition']}: {c.get('description', '')}", origin=f"{root}/conditions/{c['condition']}"
            )
            for c in report["conditions"]
        ),
        name="the camera's first frame under each condition",
    )
    return rrb.Vertical(trials, frames, row_shares=[3, 2])


def _trials_views(root: str, title: str) -> Any:
    import rerun.blueprint as rrb

    return rrb.Horizontal(
        rrb.Spatial3DView(
            name=f"{title}: trials (green success, red failure)",
            origin=f"{root}/world",
            eye_controls=eye(position=(0.95, -0.75, 0.75), look_target=(0.45, 0.0, 0.3)),
        ),
        rrb.Vertical(
            rrb.TextDocumentView(name=f"{title}: trials, failures first", origin=f"{root}/table"),
            rrb.TimeSeriesView(
                name="offset from the goal's line of sight [cm] over trial time [s]",
                origin=f"{root}/offset",
                plot_legend=rrb.PlotLegend(visible=False),
            ),
            row_shares=[3, 2],
        ),
        column_shares=[3, 2],
    )


def _blueprint(*views: Any) -> Any:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        *views,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def _log_deploy(rec: Any, folder: Path) -> None:
    rr = rerun()
    report, trials = load_trials(folder)
    scene = _scene(report, trials)
    _log_scene(rr, rec, "deploy/world", scene)
    log_trials(rr, rec, "deploy", trials, scene)
    config = report.get("config", {})
    policy = "/".join(Path(str(config.get("policy", "?"))).parts[-3:])
    poses = config.get("poses") or "default"
    table = trials_table(trials, f"deploy run {folder.name}: policy {policy}, poses {poses}")
    rec.log("deploy/table", rr.TextDocument(table, media_type=rr.MediaType.MARKDOWN), static=True)
    _log_condition_frames(rr, rec, "deploy", report, trials)


def _study_trials(folder: Path, row: dict[str, Any]) -> tuple[dict[str, Any] | None, list[Trial]]:
    """Every seed's default-pose trials of one shard (labels prefixed by the seed)."""
    report, out = None, []
    for seed in row.get("seeds", []):
        run = folder / "deploy" / row["name"] / f"seed-{seed['seed']}" / "default"
        if not (run / "report.json").is_file():
            continue
        report, trials = load_trials(run)
        out += [t._replace(label=f"s{seed['seed']}-{t.label}") for t in trials]
    return report, out


def _log_results(rr: Any, rec: Any, folder: Path) -> None:
    """The study's own success-vs-minutes plot (success_vs_minutes.png) and its results.md tables."""
    png = folder / "success_vs_minutes.png"
    if png.is_file():
        rec.log("study/success", rr.EncodedImage(path=png), static=True)
    md = folder / "results.md"
    text = md.read_text() if md.is_file() else f"no results.md in {folder}"
    rec.log("study/results", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def _log_study(rec: Any, folder: Path, results: dict[str, Any]) -> None:
    rr = rerun()
    rows = results.get("rows", [])
    _log_results(rr, rec, folder)
    for row in rows:
        report, trials = _study_trials(folder, row)
        root = f"study/{row['name']}"
        scene = _scene(report or {}, trials)
        _log_scene(rr, rec, f"{root}/world", scene)
        log_trials(rr, rec, root, trials, scene)
        title = f"{row['name']} ({row['minutes']:g} demo minutes, {row.get('images', '?')} images), default poses"
        rec.log(
            f"{root}/table", rr.TextDocument(trials_table(trials, title), media_type=rr.MediaType.MARKDOWN), static=True
        )


def _study_blueprint(rows: list[dict[str, Any]]) -> Any:
    import rerun.blueprint as rrb

    # The curve is the study's own plot, an image: a time-series view plots over the active timeline, and
    # that is trial_time for the trials below.
    curve = rrb.Horizontal(
        rrb.Spatial2DView(name="success rate over demo minutes", origin="study/success"),
        rrb.TextDocumentView(name="results.md", origin="study/results"),
    )
    tabs = [_trials_views(f"study/{r['name']}", r["name"]) for r in rows]
    for tab, row in zip(tabs, rows, strict=True):
        tab.name = row["name"]
    return _blueprint(rrb.Vertical(curve, rrb.Tabs(*tabs), row_shares=[2, 3]))


def view_dir(folder: Path, out: Path | None, spawn: bool, serve: bool) -> Path | None:
    """Logs a deploy run's or a study's directory (see the module docstring).

    Raises:
        LabError: the directory holds neither a deploy report nor study results, or a file is unreadable.
    """
    if (folder / "report.json").is_file():
        kind = "deploy"
        bp = _blueprint(_deploy_views("deploy", folder.name, _read_json(folder / "report.json")))

        def fill() -> None:
            _log_deploy(rec, folder)

    elif (folder / "results.json").is_file():
        kind = "experiment"
        results = _read_json(folder / "results.json")
        bp = _study_blueprint(results.get("rows", []))

        def fill() -> None:
            _log_study(rec, folder, results)

    else:
        raise LabError(
            f"{folder} is neither a deploy run (report.json) nor a study (results.json); "
            "`demotape view` takes a session .mcap, a deploy --out directory or an experiment --out directory"
        )
    rec = new_recording(kind, folder.resolve().name)
    if out is None:
        show(rec, bp, fill, spawn, serve)
        return None
    if out.exists():
        raise LabError(f"{out} exists; choose another name or delete it")
    return save_rrd(out, rec, bp, fill)
