"""Regenerates the documentation's pictures (docs/images/*.png) from real runs, with the Rerun viewer's own
`--screenshot-to` (through ../shared/tools/rerun-screenshot, headless). Run it again whenever a blueprint
changes.

    python tools/screenshots.py [--work /tmp/demotape-shots] [--out docs/images] [--study STUDY_DIR]
                                [--deploy DEPLOY_DIR] [--learn LEARN_JSON] [--sensors [SESSION.mcap]]
                                [--only-sensors]

On a fresh clone it runs `demotape quickstart` (about 3 minutes on 2 cores) and a 9 x 2 `demotape deploy`
of its policy into --work (each skipped when already there), views them, and takes a picture of:

- session.png: the quickstart's session with its policy (arm, camera in the scene, per-axis twists);
- replay.png: the replay against the teacher;
- deploy.png: the 9 x 2 deploy run, or --deploy DIR (a run with failures reads better);
- study.png: the study view of --study DIR (an `experiment --out` directory), when given;
- learning.png: the live view of a session with the learning panels (`--learn`) filled from --learn FILE's
  checkpoints (a learn.json), one every few seconds of a short recorded session, when given;
- demotape.png: the README's first picture: the session, with the replay and the deploy run beside it;
- with --sensors (alone: --only-sensors) a session with the sensors beyond the wrist camera (docs/player.md,
  "Sensors"): sensors.png (every camera's image and pinhole, the twist tab), wrench.png (the wrench tab, the
  3-D view close to the tool and its force arrow) and camera-NAME.png for each other camera (its image beside
  the 3-D scene seen from behind it). SESSION.mcap is any such session (a dynamic two-camera session with a
  real wrench reads best); without one, a 20 s synthetic session is recorded (tests/player/_rig.py: the sim's
  renders of a world-fixed `scene` and a flange-mounted `hand` camera, a gripper tool, and tests/_sensors.py's
  synthetic wrench and gripper opening).

Each picture is 1600 x 1000 viewer points, taken at 2x, saved at 1x with a 256-colour palette (< 300 KB).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT.parent / "shared" / "tools" / "rerun-screenshot"
WINDOW = "1600x1000"
BIN = Path(sys.executable).parent


def _run(*args: str | Path) -> None:
    print("+", " ".join(map(str, args)), flush=True)
    subprocess.run([str(a) for a in args], check=True)


def _screenshot(tool: Path, rrd: Path, png: Path, method: Image.Quantize = Image.Quantize.MEDIANCUT) -> None:
    """The viewer's picture of `rrd`, halved to 1600 x 1000 and palettised (by `method`: the sensor pictures'
    octree keeps a small yellow force arrow yellow, where median cut turns it red)."""
    raw = png.with_suffix(".raw.png")
    env_path = f"{BIN}:{os.environ.get('PATH', '')}"
    print("+", tool, rrd, raw, flush=True)
    subprocess.run([str(tool), str(rrd), str(raw), WINDOW], check=True, env={**os.environ, "PATH": env_path})
    image = Image.open(raw).convert("RGB")
    image = image.resize((image.width // 2, image.height // 2), Image.Resampling.LANCZOS)
    image.quantize(256, method=method).save(png, optimize=True)
    raw.unlink()
    print(f"  {png} ({png.stat().st_size / 1e3:.0f} kB)")


def _montage(parts: list[tuple[Path, str]], out: Path, width: int = 1600) -> None:
    """The first picture large on the left, the others stacked on its right, each with a caption."""
    main_w = round(width * 2 / 3)
    side_w = width - main_w - 6
    images = [Image.open(p).convert("RGB") for p, _ in parts]
    main = images[0].resize((main_w, round(images[0].height * main_w / images[0].width)), Image.Resampling.LANCZOS)
    sides = [i.resize((side_w, round(i.height * side_w / i.width)), Image.Resampling.LANCZOS) for i in images[1:]]
    caption = 30
    height = max(caption + main.height, sum(caption + s.height for s in sides))
    sheet = Image.new("RGB", (width, height), (18, 18, 18))
    draw = ImageDraw.Draw(sheet)
    try:
        font: ImageFont.ImageFont | ImageFont.FreeTypeFont = ImageFont.load_default(size=20)
    except TypeError:  # Pillow < 10.1 has one size
        font = ImageFont.load_default()
    draw.text((8, 4), parts[0][1], fill=(235, 235, 235), font=font)
    sheet.paste(main, (0, caption))
    y = 0
    for tile, (_, text) in zip(sides, parts[1:], strict=True):
        draw.text((main_w + 14, y + 4), text, fill=(235, 235, 235), font=font)
        sheet.paste(tile, (main_w + 6, y + caption))
        y += caption + tile.height
    sheet.quantize(256, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    print(f"  {out} ({out.stat().st_size / 1e3:.0f} kB)")


def _view(target: Path, rrd: Path, *extra: str) -> Path:
    if not rrd.exists():
        _run(BIN / "demotape", "view", target, "--save", rrd, *extra)
    return rrd


def _learning_rrd(learn_json: Path, work: Path) -> Path:
    """A short scripted session through the live view with its learning panels, the checkpoints of
    `learn_json` arriving one every 5 s of session clock, saved as an .rrd instead of served."""
    import json

    from demotape.player.live import LiveView
    from demotape.player.view import session_blueprint
    from demotape.recorder import RecordConfig, record_session

    rrd = work / "learning.rrd"
    checkpoints = json.loads(learn_json.read_text())["checkpoints"]
    view = LiveView("serve", "learning", grpc_port=0, web_port=0, learning=True)
    view.rec.save(rrd, default_blueprint=session_blueprint(learning=True))

    def observe(tick: object, jpeg: bytes | None) -> None:
        view(tick, jpeg)  # type: ignore[arg-type]
        due = view.ticks // 150  # a checkpoint every 5 s at 30 Hz
        if due <= len(checkpoints) and view.ticks % 150 == 0:
            view.learned(checkpoints[due - 1])

    seconds = 5 * len(checkpoints) + 3
    record_session(RecordConfig(out_dir=work / "learning-session", minutes=seconds / 60), observer=observe)
    view.close()
    view.rec.flush()
    return rrd


def _sensor_session(work: Path) -> Path:
    """The synthetic sensor session of the pictures (see the module docstring), recorded once into `work`."""
    found = sorted((work / "sensor-session").glob("*.mcap"))
    if found:
        return found[0]
    sys.path.insert(0, str(ROOT))
    from demotape.robot.task.rig import CameraSpec
    from tests._sensors import SCENE_CAMERA
    from tests.player._rig import GRIPPER, record_rig_session

    scene = CameraSpec("scene", "world", SCENE_CAMERA.position, SCENE_CAMERA.look_at, 320, 240, rate_hz=15.0)
    hand = CameraSpec("hand", "flange", (0.08, 0.0, 0.01), (0.0, 0.0, 0.16), 160, 120, rate_hz=15.0)
    (work / "sensor-session").mkdir(parents=True, exist_ok=True)
    return record_rig_session(work / "sensor-session", (scene, hand), GRIPPER, seconds=20.0, size=224)


def _sensor_rrds(session_path: Path, views: Path) -> dict[str, Path]:
    """The sensor pictures' .rrd files: one session logged under each picture's layout (time at its end)."""
    import rerun.blueprint as rrb

    from demotape.player import load_session
    from demotape.player.rr import new_recording, save_rrd
    from demotape.player.scene import CAMERA, EE, WORLD
    from demotape.player.sensors import layout
    from demotape.player.view import log_session, session_blueprint

    session = load_session(session_path)
    sensors = layout(session)
    blueprints = {"sensors": session_blueprint(sensors=sensors)}
    if session.ee_pose is not None:
        tip = _at_flange(session, (0.0, 0.0, float((session.metadata.get("tool") or {}).get("length", 0.0))))
        # The tool seen from the side, level with its tip, without the frustums in front of it.
        near = _eye(np.add(tip, (0.12, -0.38, 0.04)), tip)
        frustums = (CAMERA, *(path for _, path in sensors.cameras if path.startswith(EE)))
        blueprints["wrench"] = session_blueprint(sensors=sensors, tab="wrench", eye=near, hidden=frustums)
    for name, path in sensors.cameras:
        spec = session.cameras[name].spec or {}
        p, at = np.asarray(spec.get("position", (0, 0, 0)), float), np.asarray(spec.get("look_at", (0, 0, 1)), float)
        if spec.get("mount") == "world":  # behind the camera and above it, looking where it looks
            seen = _eye(p + 0.6 * (p - at) + np.array([0.0, 0.0, 0.25]), at)
        else:  # beside the flange camera at the session's end
            here = _at_flange(session, p)
            seen = _eye(here + np.array([0.2, -0.3, 0.12]), here)
        world = rrb.Spatial3DView(name="world", origin=WORLD, eye_controls=seen)
        parts = rrb.Horizontal(rrb.Spatial2DView(name=f"{name} camera", origin=path), world)
        blueprints[f"camera-{name}"] = rrb.Blueprint(
            parts, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed")
        )
    out = {}
    for shot, bp in blueprints.items():
        bp.time_panel = rrb.TimePanel(state="collapsed", play_state="following")  # the whole session plotted
        rrd = views / f"{shot}.rrd"
        rrd.unlink(missing_ok=True)
        rec = new_recording("session", session.session_id)
        out[shot] = save_rrd(rrd, rec, bp, lambda rec=rec: log_session(rec, session))
    return out


def _at_flange(session: Any, point: Any) -> Any:
    """A point given in the flange frame, in the base frame at the session's last flange pose."""
    from demotape.robot.geometry import matrix_from_quat_xyzw

    pose = session.ee_pose.values[-1]
    return pose[:3] + matrix_from_quat_xyzw(pose[3:7]) @ np.asarray(point, dtype=float)


def _eye(position: Any, target: Any) -> Any:
    from demotape.player.scene import eye

    x, y, z = (float(v) for v in position)
    a, b, c = (float(v) for v in target)
    return eye((x, y, z), (a, b, c))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--work", type=Path, default=Path("/tmp/demotape-shots"))
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    parser.add_argument("--study", type=Path, help="an experiment --out directory to picture too")
    parser.add_argument("--deploy", type=Path, help="picture this deploy run instead of the 9 x 2 one")
    parser.add_argument("--learn", type=Path, help="a learn.json whose checkpoints fill the learning panels")
    parser.add_argument("--tool", type=Path, default=TOOL, help="the screenshot script")
    parser.add_argument(
        "--sensors", nargs="?", type=Path, const=Path(), help="picture a session with the sensors (default: synthetic)"
    )
    parser.add_argument("--only-sensors", action="store_true", help="only the sensor pictures (implies --sensors)")
    args = parser.parse_args()
    if not args.tool.exists() or shutil.which("rerun", path=str(BIN)) is None:
        sys.exit(f"needs {args.tool} and rerun in {BIN}")
    work, out = args.work, args.out
    work.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    views = work / "views"
    views.mkdir(exist_ok=True)
    if args.sensors is not None or args.only_sensors:
        given = args.sensors if args.sensors not in (None, Path()) else None
        for name, rrd in _sensor_rrds(given or _sensor_session(work), views).items():
            _screenshot(args.tool, rrd, out / f"{name}.png", Image.Quantize.FASTOCTREE)
        if args.only_sensors:
            return
    qs = work / "quickstart"
    if not (qs / "session.rrd").exists():
        _run(BIN / "demotape", "quickstart", "--out", qs)
    deploy_dir = args.deploy
    if deploy_dir is None:
        deploy_dir = work / "deploy-9x2"
        if not (deploy_dir / "report.json").exists():
            _run(BIN / "demotape", "deploy", qs / "run" / "last.pt", "--out", deploy_dir, "--trials", "2", "--force")
    shots = {
        "session": qs / "session.rrd",
        "replay": qs / "replay" / "replay.rrd",
        "deploy": _view(deploy_dir, views / f"deploy-{deploy_dir.name}.rrd"),
    }
    if args.study is not None:
        shots["study"] = _view(args.study, views / f"study-{args.study.name}.rrd")
    if args.learn is not None:
        shots["learning"] = _learning_rrd(args.learn, views)
    for name, rrd in shots.items():
        _screenshot(args.tool, rrd, out / f"{name}.png")
    _montage(
        [
            (out / "session.png", "1. record demonstrations: a session with its trained policy's twists"),
            (out / "replay.png", "2. replay the policy against the teacher"),
            (out / "deploy.png", "3. deploy in closed loop: every trial, failures first"),
        ],
        out / "demotape.png",
    )


if __name__ == "__main__":
    main()
