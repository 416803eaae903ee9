"""Regenerates the documentation's pictures (docs/images/*.png) from real runs, with the Rerun viewer's own
`--screenshot-to` (through ../shared/tools/rerun-screenshot, headless). Run it again whenever a blueprint
changes.

    python tools/screenshots.py [--work /tmp/demotape-shots] [--out docs/images] [--study STUDY_DIR]
                                [--deploy DEPLOY_DIR] [--learn LEARN_JSON]

On a fresh clone it runs `demotape quickstart` (about 3 minutes on 2 cores) and a 9 x 2 `demotape deploy`
of its policy into --work (each skipped when already there), views them, and takes a picture of:

- session.png: the quickstart's session with its policy (arm, camera in the scene, per-axis twists);
- replay.png: the replay against the teacher;
- deploy.png: the 9 x 2 deploy run, or --deploy DIR (a run with failures reads better);
- study.png: the study view of --study DIR (an `experiment --out` directory), when given;
- learning.png: the live view of a session with the learning panels (`--learn`) filled from --learn FILE's
  checkpoints (a learn.json), one every few seconds of a short recorded session, when given;
- demotape.png: the README's first picture: the session, with the replay and the deploy run beside it.

Each picture is 1600 x 1000 viewer points, taken at 2x, saved at 1x with a 256-colour palette (< 300 KB).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT.parent / "shared" / "tools" / "rerun-screenshot"
WINDOW = "1600x1000"
BIN = Path(sys.executable).parent


def _run(*args: str | Path) -> None:
    print("+", " ".join(map(str, args)), flush=True)
    subprocess.run([str(a) for a in args], check=True)


def _screenshot(tool: Path, rrd: Path, png: Path) -> None:
    """The viewer's picture of `rrd`, halved to 1600 x 1000 and palettised."""
    raw = png.with_suffix(".raw.png")
    env_path = f"{BIN}:{os.environ.get('PATH', '')}"
    print("+", tool, rrd, raw, flush=True)
    subprocess.run([str(tool), str(rrd), str(raw), WINDOW], check=True, env={**os.environ, "PATH": env_path})
    image = Image.open(raw).convert("RGB")
    image = image.resize((image.width // 2, image.height // 2), Image.Resampling.LANCZOS)
    image.quantize(256, method=Image.Quantize.MEDIANCUT).save(png, optimize=True)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--work", type=Path, default=Path("/tmp/demotape-shots"))
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    parser.add_argument("--study", type=Path, help="an experiment --out directory to picture too")
    parser.add_argument("--deploy", type=Path, help="picture this deploy run instead of the 9 x 2 one")
    parser.add_argument("--learn", type=Path, help="a learn.json whose checkpoints fill the learning panels")
    parser.add_argument("--tool", type=Path, default=TOOL, help="the screenshot script")
    args = parser.parse_args()
    if not args.tool.exists() or shutil.which("rerun", path=str(BIN)) is None:
        sys.exit(f"needs {args.tool} and rerun in {BIN}")
    work, out = args.work, args.out
    work.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    qs = work / "quickstart"
    if not (qs / "session.rrd").exists():
        _run(BIN / "demotape", "quickstart", "--out", qs)
    deploy_dir = args.deploy
    if deploy_dir is None:
        deploy_dir = work / "deploy-9x2"
        if not (deploy_dir / "report.json").exists():
            _run(BIN / "demotape", "deploy", qs / "run" / "last.pt", "--out", deploy_dir, "--trials", "2", "--force")
    views = work / "views"
    views.mkdir(exist_ok=True)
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
