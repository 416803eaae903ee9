"""The `demotape` command line: parses arguments into a stage's config and calls one library function.

Errors from the library become one line on stderr and exit code 2 (a traceback only with --debug);
Ctrl-C exits with 130 after the running stage has saved what it had.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ._version import __version__

EXIT_ERROR = 2
EXIT_INTERRUPTED = 130

_EPILOG = """\
examples:
  demotape quickstart --out quickstart               the whole pipeline in a few minutes
  demotape record --out recordings --minutes 2      record a 2-minute scripted teleop session in the sim
  demotape teleop --out recordings --view spawn     drive the sim arm with a gamepad, watch it live
  demotape devices                                  the gamepads and SpaceMice demotape can see
  demotape info recordings/teleop-*.mcap            what a recording (or any MCAP file) holds
  demotape info FILE.mcap --json                    the same as one JSON object
  demotape recover FILE.mcap.part -o FILE.mcap      salvage a crashed or truncated recording
  demotape slice recordings/*.mcap --out shards     nested shards cup-4 ... cup-20 (the paper's Table I)
  demotape dataset info shards/cup-16               what a shard holds
  demotape train shards/cup-16 --out runs/cup-16    fit the paper's ResNet twist regressor
  demotape export runs/cup-16/model.pt --onnx p.onnx   export for deployment (checked against torch)
  demotape view SESSION.mcap --save session.rrd     the session in Rerun (--spawn opens a viewer)
  demotape replay SESSION.mcap --policy runs/cup-16/model.pt --out replay   policy vs teacher, offline
  demotape deploy runs/cup-16/model.pt --out trials  closed loop in the sim: 9 poses x 2 trials
  demotape deploy runs/cup-16/model.pt --out t --robot ur --robot-config lab.toml   one trial on a real UR arm

The file format is documented in docs/format.md; `demotape COMMAND --help` explains each command.
"""


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _add_workspace_argument(p: argparse.ArgumentParser) -> None:
    """`--workspace TOML`, the same for every command that runs the sim's safety layer."""
    p.add_argument(
        "--workspace",
        type=Path,
        metavar="TOML",
        help="safety workspace file (default: the cup scene's, robot/default_workspace.toml)",
    )


# robot.backends.BACKENDS, spelled out so that `--help` does not import the robot room (tests/test_cli.py checks).
_ROBOTS = ("sim", "ur")


def _add_robot_arguments(p: argparse.ArgumentParser) -> None:
    """`--robot`, `--robot-config`, `--camera`: the arm a session runs on (the sim unless said); open it with
    `demotape.robot.open_robot(args.robot, args.robot_config, args.camera)`."""
    p.add_argument(
        "--robot",
        choices=_ROBOTS,
        default="sim",
        help="the arm: sim (MuJoCo, the default) or ur (a UR arm over RTDE with a wrist camera; needs "
        "pip install 'demotape[ur]', --robot-config and a safety workspace; docs/hardware.md)",
    )
    p.add_argument(
        "--robot-config",
        type=Path,
        metavar="FILE.toml",
        help="--robot ur: the robot TOML (host, speed limits, the camera's TCP pose, payload, camera); "
        "template: robot/ur5e_example.toml",
    )
    p.add_argument(
        "--camera",
        metavar="DEVICE|FILE",
        help="--robot ur: the wrist camera, /dev/video0 or a video file (default: the TOML's camera.source)",
    )


def _add_record(sub: Any) -> None:
    p = sub.add_parser(
        "record",
        help="record a scripted-teacher teleop session in the sim to MCAP",
        description="Records an M-minute (session clock) teleop session of the simulated eye-in-hand UR arm: "
        "the scripted teacher repositions the arm and cup with the record button off, then servos the "
        "camera above the cup with it on. Every 30 Hz tick is captured. The file opens in Foxglove, "
        "Rerun (`rerun FILE.mcap`), rosbags and `ros2 bag`. The last line printed is the file's path. "
        "Sim only: the scripted teacher needs the sim's cup position; on a real arm a person teleoperates.",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="directory for the session file")
    p.add_argument(
        "--minutes",
        type=_positive_float,
        default=2.0,
        metavar="M",
        help="session length on the session clock [min] (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="seeds the teacher: same seed, same session (default: 0)")
    p.add_argument("--camera-size", type=int, default=224, metavar="N", help="square image size [px] (default: 224)")
    p.add_argument("--jpeg-quality", type=int, default=90, metavar="Q", help="JPEG quality 1-100 (default: 90)")
    _add_workspace_argument(p)
    p.add_argument(
        "--realtime",
        action="store_true",
        help="pace the sim to the wall clock, as hardware runs (default: as fast as it can)",
    )
    p.add_argument(
        "--compression",
        choices=("zstd", "lz4", "none"),
        default="zstd",
        help="MCAP chunk compression (default: zstd)",
    )
    p.add_argument(
        "--perturb",
        type=float,
        default=0.0,
        metavar="F",
        help="DART-style push during demos, std as a fraction of full stick: the arm drifts off and the teacher's "
        "recorded corrections cover the states a policy's errors lead to (default: 0, off)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_record)


def _add_view_mode_argument(p: argparse.ArgumentParser) -> None:
    """`--view spawn|serve|none`: a live Rerun view while the session records."""
    p.add_argument(
        "--view",
        choices=("spawn", "serve", "none"),
        default="none",
        help="live Rerun view while recording: spawn opens a viewer here; serve hosts gRPC + the web viewer "
        "for a headless or remote machine and prints the URL; none (default)",
    )
    p.add_argument("--grpc-port", type=int, default=None, metavar="PORT", help="gRPC port for --view serve")
    p.add_argument(
        "--web-port", type=int, default=None, metavar="PORT", help="web viewer port for --view serve (0: none)"
    )


def _add_teleop(sub: Any) -> None:
    p = sub.add_parser(
        "teleop",
        help="a person drives the arm with a gamepad or SpaceMouse; records one session to MCAP",
        description="Records a teleop session driven by a person: the same world, safety workspace, 30 Hz loop "
        "and file contract as `record`, with a gamepad (SDL) or 3Dconnexion SpaceMouse (HID) as the command "
        "source. Press the record button to start a demonstration and again to end it; hold the deadman "
        "button to move (released: zero twist). A device that disappears commands zero twist at once and is "
        "picked up again when it returns. The session runs until --minutes or Ctrl-C; the last line printed "
        "is the file's path. Mappings and buttons: docs/teleop.md; see `demotape devices` for names.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  demotape devices                                  which gamepads and SpaceMice are attached\n"
        "  demotape teleop --out recordings --view spawn     drive with the first gamepad, watch live\n"
        "  demotape teleop --out rec --device spacemouse --minutes 10\n"
        "  demotape teleop --out rec --map my_pad.toml --view serve   headless: open the printed URL\n"
        "  demotape teleop --out rec --robot ur --robot-config lab.toml --camera /dev/video0   a real UR arm\n",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="directory for the session file")
    p.add_argument(
        "--device", choices=("gamepad", "spacemouse"), default="gamepad", help="input device (default: gamepad)"
    )
    p.add_argument(
        "--device-name", default="", metavar="NAME", help="which device: a part of its name (default: the first)"
    )
    p.add_argument(
        "--map", type=Path, metavar="TOML", help="device mapping (default: robot/gamepad.toml or spacemouse.toml)"
    )
    p.add_argument(
        "--minutes",
        type=_positive_float,
        default=None,
        metavar="M",
        help="session length [min] (default: until Ctrl-C)",
    )
    p.add_argument("--camera-size", type=int, default=224, metavar="N", help="square image size [px] (default: 224)")
    _add_workspace_argument(p)
    _add_view_mode_argument(p)
    _add_robot_arguments(p)
    p.set_defaults(func=_cmd_teleop)


def _add_devices(sub: Any) -> None:
    p = sub.add_parser(
        "devices",
        help="list the gamepads and SpaceMice demotape can see",
        description="Lists attached gamepads (through SDL's GameController API) and 3Dconnexion SpaceMice "
        "(through HID), each with the name to pass as `teleop --device-name` or `deploy --takeover-device`.",
    )
    p.add_argument("--json", action="store_true", help="one JSON object instead of text")
    p.set_defaults(func=_cmd_devices)


def _add_info(sub: Any) -> None:
    p = sub.add_parser(
        "info",
        help="summarise an MCAP file: duration, demos, per-topic counts and rates, metadata",
        description="Reads every record of an MCAP file (no index needed, so files from any writer and "
        "truncated files work) and prints its duration, recorded (record-button on) time, number of demos, "
        "per-topic count, rate and largest gap, and the session metadata. Demo fields are null for files "
        "without a /teleop/recording topic.",
    )
    p.add_argument("file", type=Path, metavar="FILE.mcap")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.set_defaults(func=_cmd_info)


def _add_recover(sub: Any) -> None:
    p = sub.add_parser(
        "recover",
        help="salvage a crashed or truncated recording into a valid, indexed MCAP",
        description="Copies every complete message (and the schemas, channels, metadata and attachments) of "
        "a truncated or crashed MCAP into a new, fully indexed file, and reports how many were kept and "
        "where the source broke. The source is never modified.",
    )
    p.add_argument("file", type=Path, metavar="BROKEN.mcap[.part]")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="FIXED.mcap",
        help="output file (default: x.mcap.part -> x.mcap, x.mcap -> x.recovered.mcap)",
    )
    p.add_argument("--force", action="store_true", help="overwrite the output if it exists")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_cmd_recover)


def _minutes_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated minutes like 4,8,12, got {text!r}") from None
    if not values or any(not v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"minutes must be positive, got {text!r}")
    return values


def _add_slice(sub: Any) -> None:
    p = sub.add_parser(
        "slice",
        help="slice recordings by demo minutes into nested training shards (Table I)",
        description="Builds one shard NAME-M per M in --minutes from demotape sessions and ROS 2 bags: every "
        "demo frame (record button on; in bags, every frame) whose demo clock is under M minutes, paired with "
        "the teacher twist in force at its capture time. The demo clock is session-clock time from the first "
        "frame of the earliest input and keeps running while paused (repositioning counts as demo time, as in "
        "the paper); idle time between inputs counts up to --max-gap. See docs/dataset.md.",
    )
    p.add_argument(
        "inputs",
        nargs="+",
        type=Path,
        metavar="INPUT",
        help="session .mcap files, bare ROS 2 .mcap files or rosbag2 directories",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="directory for the shards")
    p.add_argument(
        "--minutes",
        type=_minutes_list,
        default=(4.0, 8.0, 12.0, 16.0, 20.0),
        metavar="M,M,...",
        help="shard lengths in demo minutes (default: 4,8,12,16,20)",
    )
    p.add_argument("--name", default="cup", help="shard name prefix (default: cup -> cup-4, cup-8, ...)")
    p.add_argument(
        "--fps",
        type=_positive_float,
        metavar="F",
        help="keep F images per second of recorded time, evenly spaced (default: all)",
    )
    p.add_argument("--image-topic", metavar="T", help="image topic (default: demotape's, else the only one)")
    p.add_argument("--twist-topic", metavar="T", help="teacher twist topic (default: /teleop/twist, else the only one)")
    p.add_argument(
        "--max-gap",
        type=float,
        default=120.0,
        metavar="S",
        help="idle seconds between inputs that count as demo time at most (default: 120)",
    )
    p.add_argument(
        "--val-fraction",
        type=float,
        default=0.1,
        metavar="X",
        help="share of whole demos held out for validation (default: 0.1)",
    )
    p.add_argument("--seed", type=int, default=0, help="seeds the train/val split (default: 0)")
    p.add_argument(
        "--no-corrections",
        dest="corrections",
        action="store_false",
        help="leave out the corrections of deploy sessions (an operator's takeovers, record button on); by "
        "default they are demonstrations whose rows are marked origin=correction and whose time is human time",
    )
    p.add_argument(
        "--extend",
        type=Path,
        metavar="SHARD",
        help="DAgger's aggregation: one new shard named --name holding every row of SHARD, then every "
        "demonstration and correction of the inputs (--minutes is not used)",
    )
    p.add_argument("--force", action="store_true", help="replace existing shards")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_slice)


def _add_dataset(sub: Any) -> None:
    p = sub.add_parser("dataset", help="inspect training shards", description="Inspect training shards.")
    dsub = p.add_subparsers(dest="dataset_command", metavar="COMMAND", required=True)
    info = dsub.add_parser(
        "info",
        help="a shard's manifest summary",
        description="Prints a shard's manifest summary after checking its files against it.",
    )
    info.add_argument("shard", type=Path, metavar="DIR")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=_cmd_dataset_info)


def _add_train(sub: Any) -> None:
    p = sub.add_parser(
        "train",
        help="train the paper's ResNet twist regressor on a shard",
        description="Fits TwistNet (a ResNet trunk without pooling and classifier, a 1x1 reduction, new fully "
        "connected layers, 6 outputs: the end-effector twist) on a shard's training split, validating on its "
        "held-out demos each epoch. Writes RUN_DIR/metrics.csv, loss_curve.png, model.pt (best by validation "
        "loss) and last.pt (for --resume). Under torchrun (WORLD_SIZE > 1) it trains data-parallel.",
    )
    p.add_argument("shard", type=Path, metavar="SHARD_DIR")
    p.add_argument("--out", required=True, type=Path, metavar="RUN_DIR")
    p.add_argument(
        "--preset",
        choices=("fast", "paper"),
        help="start from a study preset's training settings (fast: 96 px, half-width ResNet-18 with layer4 "
        "dilated, bf16, quarter turns, group scales, 20 epochs; paper: 224 px ResNet-18, 30 epochs); any flag "
        "given explicitly wins (default: none, TrainConfig's defaults)",
    )
    p.add_argument("--epochs", type=int, help="passes over the training split (default: 20)")
    p.add_argument("--batch-size", type=int, help="images per step (default: 32)")
    p.add_argument("--lr", type=float, help="peak AdamW learning rate, cosine decay (default: 1e-3)")
    p.add_argument("--image-size", type=int, help="model input [px], a multiple of 32 (default: 224)")
    p.add_argument("--arch", choices=("resnet18", "resnet34"), default="resnet18")
    p.add_argument(
        "--pretrained",
        type=Path,
        metavar="PATH",
        help="torchvision ImageNet weights (.pth or .safetensors) for the trunk (default: from scratch)",
    )
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--reduce-channels",
        type=int,
        default=32,
        metavar="C",
        help="channels of the new 1x1 reduction convolution (default: 32)",
    )
    p.add_argument("--hidden", type=int, default=256, metavar="H", help="hidden fully connected width (default: 256)")
    p.add_argument("--base-width", type=int, metavar="W", help="trunk width; 64 is the real ResNet (default: 64)")
    p.add_argument(
        "--output-stride",
        type=int,
        choices=(16, 32),
        help="trunk downsampling; 16 dilates layer4 for twice the feature map's side (default: 32)",
    )
    p.add_argument(
        "--precision", choices=("fp32", "bf16"), help="bf16: autocast, 1.5-2x faster with AMX (default: fp32)"
    )
    p.add_argument(
        "--target-scale",
        choices=("axis", "group"),
        help="normalise each twist component by its own std, or linear and angular by one each (default: axis)",
    )
    p.add_argument(
        "--rotate90",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="quarter-turn each image and its twist with it: the view after a yaw about the optical axis",
    )
    p.add_argument("--augment", action="store_true", help="photometric augmentation of training images")
    p.add_argument(
        "--correction-weight",
        type=int,
        default=1,
        metavar="W",
        help="each correction row (an operator's takeover in deployment, sliced from deploy sessions) is seen W "
        "times per epoch, as IWR weights interventions (default: 1, the same as a demonstration)",
    )
    p.add_argument(
        "--cache-images",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="decode each image once and keep the resized pixels in memory for all epochs",
    )
    p.add_argument("--workers", type=int, default=2, help="image decoding threads (default: 2)")
    p.add_argument("--resume", action="store_true", help="continue RUN_DIR from its last completed epoch")
    p.add_argument("--force", action="store_true", help="start over in a RUN_DIR that holds a run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train)


def _add_export(sub: Any) -> None:
    p = sub.add_parser(
        "export",
        help="export a trained policy to ONNX or TorchScript",
        description="Exports RUN_DIR/model.pt with the twist de-normalisation built in: input `image` "
        "(Bx3xSxS float32, ImageNet-normalised RGB), output `twist` (Bx6, m/s and rad/s). The export is run on "
        "random inputs and must match the torch model within 1e-4, or nothing is written.",
    )
    p.add_argument("checkpoint", type=Path, metavar="RUN_DIR/model.pt")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--onnx", type=Path, metavar="OUT.onnx")
    target.add_argument("--torchscript", type=Path, metavar="OUT.pt")
    p.add_argument("--force", action="store_true", help="overwrite the output")
    p.set_defaults(func=_cmd_export)


def _add_view(sub: Any) -> None:
    p = sub.add_parser(
        "view",
        help="log a session, a deploy run or a study to Rerun with a default layout",
        description="Logs a session to Rerun: the camera (JPEG passed through) and, in the 3-D world, the arm from "
        "the joint states, the camera as a pinhole with its image, the end-effector path, cup and safety workspace; "
        "teleop/safety/applied/policy twists one plot per axis; the record button and demo boundaries; timelines "
        "session_time and frame. With --policy the policy runs on every frame and its twist is shown beside the "
        "teacher's. A deploy --out directory shows every trial (failures first, paths coloured by outcome); an "
        "experiment --out directory its success curve and each shard's trials.",
    )
    p.add_argument("session", type=Path, metavar="SESSION.mcap|DIR")
    p.add_argument("--policy", type=Path, metavar="RUN/model.pt", help="also show this policy's twist per frame")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--save", type=Path, metavar="OUT.rrd", help="write an .rrd file (default: SESSION.rrd)")
    out.add_argument("--spawn", action="store_true", help="open a Rerun viewer")
    out.add_argument("--serve", action="store_true", help="serve over gRPC for a remote viewer (prints its URL)")
    p.set_defaults(func=_cmd_view)


def _add_replay(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="run a policy offline over recorded frames and compare it with the teacher",
        description="Runs the policy over every recorded (button-on) frame of the sessions (or over a shard "
        "directory's validation split) and writes OUT_DIR/report.json (per-axis MAE/RMSE, cosine similarity of "
        "the linear and angular parts, per demo, and the worst time windows), OUT_DIR/replay.rrd and "
        "OUT_DIR/policy.mcap (/policy/twist on the images' timestamps, to overlay on the recording).",
    )
    p.add_argument("sessions", nargs="+", type=Path, metavar="SESSION.mcap|SHARD_DIR")
    p.add_argument("--policy", required=True, type=Path, metavar="RUN/model.pt")
    p.add_argument("--out", required=True, type=Path, metavar="OUT_DIR")
    p.add_argument("--window", type=float, default=2.0, metavar="S", help="ranked error window [s] (default: 2.0)")
    p.add_argument("--top", type=int, default=10, metavar="K", help="how many worst windows (default: 10)")
    p.add_argument("--force", action="store_true", help="replace an earlier replay in OUT_DIR")
    p.set_defaults(func=_cmd_replay)


def _trials(text: str) -> tuple[int | None, int]:
    """`9x2` -> (9, 2): poses x trials per pose; a bare `2` means 2 trials of every pose."""
    try:
        if "x" in text:
            poses, trials = text.lower().split("x")
            return int(poses), int(trials)
        return None, int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected POSESxTRIALS like 9x2, got {text!r}") from None


def _add_deploy(sub: Any) -> None:
    p = sub.add_parser(
        "deploy",
        help="closed-loop deployment of a policy in the sim (the paper's protocol)",
        description="Runs the policy in closed loop at 30 Hz of session clock: image -> policy -> t_network; "
        "t_final = t_network + t_safety, clamped to the speed limits. The cup is fixed; 9 start poses (5 close, 4 "
        "further; --poses for another set) x 2 trials, seeded so a pose's trials differ. Success = the teacher's "
        "goal test held within --timeout. Every trial is recorded as a deploy session; DIR/report.json and a "
        "table give the success rate and time to goal per pose and overall. With --robot ur, one trial runs on "
        "the real arm from wherever it stands (no start poses, no cup) until --timeout or Ctrl-C; success is "
        "not judged there (the goal test needs the sim's cup), the session file shows what happened.",
    )
    p.add_argument("policy", type=Path, metavar="RUN/model.pt")
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument(
        "--trials",
        type=_trials,
        default=(None, 2),
        metavar="POSESxN",
        help="start poses x trials per pose (default: 9x2; the pose count must match the pose set)",
    )
    p.add_argument(
        "--poses",
        metavar="SET|FILE",
        help="start poses: 'default' (the paper's 9), 'holdout' (a second 9 of the same spread, never tuned on), "
        "or a file of TOML [[pose]] tables or a JSON list (default: default)",
    )
    _add_workspace_argument(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=60.0, metavar="S", help="session seconds per trial (default: 60)")
    p.add_argument(
        "--runtime",
        choices=("auto", "onnxruntime", "torch"),
        default="auto",
        help="policy runtime; auto: ONNX Runtime where installed (the fast one on a CPU), else torch (default: auto)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="run trials in N processes, the cores shared out between them; the same trials as one (default: 1)",
    )
    p.add_argument(
        "--takeover",
        choices=("teacher", "gamepad", "spacemouse"),
        default=None,
        help="HG-DAgger: an operator may take over from the policy and their corrections are recorded as "
        "demonstrations (record button on, /teleop/intervention marks them). gamepad/spacemouse: a person "
        "holds the takeover button to drive (trials then run in real time); teacher: the scripted teacher takes "
        "over by the rule in docs/teleop.md (cup leaving the image centre, tilt past the demos' range, or no "
        "progress for 3 s) and hands back at the goal. The report counts takeovers and their time",
    )
    p.add_argument("--takeover-device", default="", metavar="NAME", help="which gamepad or SpaceMouse (default: first)")
    p.add_argument("--takeover-map", type=Path, metavar="TOML", help="its mapping (default: the shipped one)")
    p.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="pace trials to the wall clock (default: on when a person takes over, else as fast as it can)",
    )
    _add_view_mode_argument(p)
    p.add_argument("--force", action="store_true", help="replace an earlier report in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_robot_arguments(p)
    p.set_defaults(func=_cmd_deploy)


def _add_quickstart(sub: Any) -> None:
    p = sub.add_parser(
        "quickstart",
        help="the whole pipeline on the sim default: record, slice, train, deploy, replay, view",
        description="Records a few minutes of scripted demonstrations, slices one shard, trains a short CPU run, "
        "deploys 3 closed-loop trials, replays the policy against the teacher and logs it all to Rerun; prints "
        "each artifact's path and how to open it. A few minutes on a 2-core CPU.",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument("--minutes", type=_positive_float, default=6.0, help="demonstration minutes (default: 6)")
    p.add_argument("--image-size", type=int, default=96, help="policy input [px] (default: 96)")
    p.add_argument("--epochs", type=int, default=20, help="training epochs (default: 20)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--force", action="store_true", help="replace an earlier quickstart in DIR")
    p.set_defaults(func=_cmd_quickstart)


def _add_experiment(sub: Any) -> None:
    p = sub.add_parser(
        "experiment",
        help="the paper's whole study in the sim (record, slice cup-4..20, train, deploy, results)",
        description="Records 20 minutes of demonstrations, slices cup-4 ... cup-20, trains one policy per shard and "
        "seed, deploys each from 9 poses x 2 trials (the 16- and 20-minute ones also from 9 held-out poses), and "
        "writes DIR/results.md (the Table I analog, success per shard as mean and range over the seeds beside the "
        "paper's, the wall time of each stage), results.json and success_vs_minutes.png. Resumable: a rerun skips "
        "finished stages. Reproducible: the same command and --seed give the same study, trial for trial.",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument(
        "--preset",
        choices=("fast", "paper"),
        default="fast",
        help="fast: 96 px, half-width ResNet-18, 20 epochs, DART demos, quarter-turn augmentation (a 2-core CPU "
        "in about 13 minutes per seed plus 2 for the recording); paper: 224 px, the full ResNet-18, 30 epochs (a GPU)",
    )
    p.add_argument("--minutes", type=_minutes_list, default=(4.0, 8.0, 12.0, 16.0, 20.0), metavar="M,M,...")
    p.add_argument("--poses", metavar="SET|FILE", help="deployment start poses: default, holdout or a file")
    p.add_argument(
        "--holdout-poses",
        default="holdout",
        metavar="SET|FILE",
        help="a second pose set the 16- and 20-minute policies are also deployed from; 'none' skips it "
        "(default: holdout, 9 poses never tuned on)",
    )
    p.add_argument(
        "--holdout-minutes",
        type=_minutes_list,
        default=(16.0, 20.0),
        metavar="M,M,...",
        help="the shards also deployed from --holdout-poses (default: 16,20)",
    )
    p.add_argument("--seed", type=int, default=0, help="seeds the recording, the split, training and trials")
    p.add_argument(
        "--seeds",
        type=int,
        default=1,
        metavar="N",
        help="training runs per shard (seeds SEED ... SEED+N-1): results.md gives the mean and range (default: 1)",
    )
    p.add_argument(
        "--dagger",
        type=int,
        default=0,
        metavar="N",
        help="after each shard's first training, N HG-DAgger rounds: deploy with the scripted teacher ready to take "
        "over from start poses drawn like the demos', aggregate its corrections, retrain, evaluate; results.md "
        "shows success against human minutes for BC and DAgger side by side (default: 0, none)",
    )
    p.add_argument(
        "--dagger-trials", type=int, default=18, metavar="T", help="collection trials per round (default: 18)"
    )
    p.add_argument(
        "--dagger-minutes",
        type=_minutes_list,
        default=(),
        metavar="M,M,...",
        help="shards DAgger starts from (default: all)",
    )
    p.add_argument(
        "--correction-weight",
        type=int,
        default=1,
        metavar="W",
        help="correction rows count W times in DAgger retraining (IWR-style; default: 1)",
    )
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="local: the stages on this machine; ray: each stage a Ray task on a Ray instance started here or "
        "on --ray-address (pip install 'demotape[ray]'); the same results either way (default: local)",
    )
    p.add_argument(
        "--ray-address", metavar="ADDR", help="a Ray cluster to run on ('auto', HOST:6379, ray://HOST:10001)"
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local: run tasks in N processes (default: 1, this process); ray: the cores of the Ray instance "
        "started here (default: all)",
    )
    p.add_argument(
        "--train-cpus",
        type=int,
        metavar="N",
        help="cores (and torch threads) each training asks for (default: what a local run trains with)",
    )
    p.add_argument("--train-gpus", type=float, default=0.0, metavar="N", help="GPUs each training asks for (ray)")
    p.set_defaults(func=_cmd_experiment)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `demotape` command."""
    parser = argparse.ArgumentParser(
        prog="demotape",
        description="Robot learning from demonstration, centred on MCAP recordings.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"demotape {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_record(sub)
    _add_teleop(sub)
    _add_devices(sub)
    _add_info(sub)
    _add_recover(sub)
    _add_slice(sub)
    _add_dataset(sub)
    _add_train(sub)
    _add_export(sub)
    _add_view(sub)
    _add_replay(sub)
    _add_deploy(sub)
    _add_quickstart(sub)
    _add_experiment(sub)
    return parser


def _cmd_record(args: argparse.Namespace) -> int:
    from demotape.recorder import RecordConfig, record_session
    from demotape.robot import TeacherConfig

    from ._console import progress_bar

    config = RecordConfig(
        out_dir=args.out,
        minutes=args.minutes,
        seed=args.seed,
        camera_size=args.camera_size,
        jpeg_quality=args.jpeg_quality,
        realtime=args.realtime,
        workspace=args.workspace,
        compression=args.compression,
        teacher=TeacherConfig(perturb=args.perturb),
    )
    with progress_bar("recording", unit="s", scale=1 / 30, enabled=not args.quiet) as update:
        result = record_session(config, progress=update)
    _print_session(result, " (interrupted)")
    return EXIT_INTERRUPTED if result.interrupted else 0


def _print_session(result: Any, interrupted: str) -> None:
    """A session's counts on stderr, then its path, the last line on stdout."""
    print(
        f"{result.frames} frames, {result.duration_s:.1f} s, {result.demos} demos, "
        f"{result.recorded_s:.1f} s recorded" + (interrupted if result.interrupted else ""),
        file=sys.stderr,
    )
    print(result.path)


def _live_view(args: argparse.Namespace, name: str, workspace: Path | None) -> Any:
    """The live view the --view flags ask for, or None."""
    if args.view == "none":
        return None
    from demotape.player.live import LiveView
    from demotape.robot import load_workspace

    view = LiveView(args.view, name, load_workspace(workspace).to_dict(), args.grpc_port, args.web_port)
    if view.url:
        print(f"live view: {view.web_url or view.url}  (or: rerun --connect {view.url})", file=sys.stderr)
    return view


def _cmd_teleop(args: argparse.Namespace) -> int:
    from demotape.recorder.teleop import TeleopConfig, teleop_session
    from demotape.robot import open_robot, workspace_path

    from ._console import progress_bar

    workspace = workspace_path(args.robot, args.robot_config, args.workspace, args.camera)
    config = TeleopConfig(
        out_dir=args.out,
        device=args.device,
        device_name=args.device_name,
        mapping=args.map,
        minutes=args.minutes,
        camera_size=args.camera_size,
        workspace=workspace,
    )
    robot = None if args.robot == "sim" else open_robot(args.robot, args.robot_config, args.camera)
    try:
        view = _live_view(args, "teleop", workspace)
        print("press the record button to start a demonstration, Ctrl-C to end the session", file=sys.stderr)
        with progress_bar("teleop", unit="s", scale=1 / 30, enabled=args.minutes is not None) as update:
            result = teleop_session(config, robot=robot, observer=view, progress=update)
    finally:
        if robot is not None:  # speedStop and the script's stop, also after Ctrl-C and SIGTERM
            robot.close()
    if view is not None:
        view.close()
    _print_session(result, " (ended with Ctrl-C)")
    return 0


def _cmd_devices(args: argparse.Namespace) -> int:
    from demotape.robot import RobotError

    found: dict[str, Any] = {}
    for kind in ("gamepad", "spacemouse"):
        try:
            if kind == "gamepad":
                from demotape.robot.gamepad import list_gamepads

                found[kind] = [{"name": n} for n in list_gamepads()]
            else:
                from demotape.robot.spacemouse import list_spacemice

                found[kind] = [{"name": n, "path": p} for n, p in list_spacemice()]
        except RobotError as err:
            found[kind] = {"error": str(err)}
    if args.json:
        print(json.dumps(found, indent=2))
        return 0
    for kind, items in found.items():
        if isinstance(items, dict):
            print(f"{kind}: unavailable: {items['error']}")
        elif not items:
            print(f"{kind}: none attached")
        for item in items if isinstance(items, list) else []:
            extra = f"  ({item['path']})" if "path" in item else ""
            print(f"{kind}: {item['name']}{extra}    --device {kind} --device-name {json.dumps(item['name'])}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from demotape.recorder.info import inspect_mcap

    from ._console import print_info

    info = inspect_mcap(args.file)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print_info(info)
    return 0


def _cmd_recover(args: argparse.Namespace) -> int:
    from demotape.recorder.recover import default_output, recover

    report = recover(args.file, args.output or default_output(args.file), force=args.force)
    if args.json:
        print(json.dumps({**report._asdict(), "output": str(report.output)}, indent=2))
        return 0
    where = (
        "source was complete" if report.source_complete else f"source broke at byte {report.broke_at}: {report.reason}"
    )
    print(f"kept {report.messages} messages ({where})", file=sys.stderr)
    for topic, n in sorted(report.per_topic.items()):
        print(f"  {topic}: {n}", file=sys.stderr)
    if report.dropped:
        print(f"  dropped {report.dropped} messages of undefined channels", file=sys.stderr)
    print(report.output)
    return 0


def _cmd_slice(args: argparse.Namespace) -> int:
    from demotape.dataset import SliceConfig, slice_sessions

    from ._console import print_table_one, stage_progress

    config = SliceConfig(
        inputs=tuple(args.inputs),
        out_dir=args.out,
        minutes=args.minutes,
        name=args.name,
        fps=args.fps,
        image_topic=args.image_topic,
        twist_topic=args.twist_topic,
        max_gap_s=args.max_gap,
        val_fraction=args.val_fraction,
        seed=args.seed,
        corrections=args.corrections,
        extend=args.extend,
        force=args.force,
        command=("demotape", *sys.argv[1:]),
    )
    with stage_progress(enabled=not args.quiet) as update:
        shards = slice_sessions(config, progress=update)
    print_table_one(shards)
    return 0


def _cmd_dataset_info(args: argparse.Namespace) -> int:
    from demotape.dataset import Shard

    from ._console import print_shard

    summary = Shard(args.shard, verify=True).summary()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print_shard(summary)
    return 0


def _train_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The training settings: a flag given wins, then the --preset's value, then TrainConfig's default."""
    from demotape.trainer.recipes import RECIPE_FIELDS as TRAIN_FIELDS
    from demotape.trainer.recipes import RECIPES as PRESETS

    settings: dict[str, Any] = {}
    if args.preset:
        settings = {k: getattr(PRESETS[args.preset], k) for k in TRAIN_FIELDS}
        settings["cache_images"] = True
    for key in (*TRAIN_FIELDS, "cache_images"):
        if getattr(args, key) is not None:
            settings[key] = getattr(args, key)
    return settings


def _cmd_train(args: argparse.Namespace) -> int:
    from demotape.trainer import TrainConfig, train

    from ._console import stage_progress

    config = TrainConfig(
        shard=args.shard,
        out_dir=args.out,
        arch=args.arch,
        pretrained=args.pretrained,
        device=args.device,
        seed=args.seed,
        resume=args.resume,
        force=args.force,
        workers=args.workers,
        augment=args.augment,
        correction_weight=args.correction_weight,
        reduce_channels=args.reduce_channels,
        hidden=args.hidden,
        **_train_settings(args),
    )
    with stage_progress(enabled=not args.quiet) as update:
        result = train(config, progress=update, say=lambda line: print(line, file=sys.stderr))
    if result.metrics:
        last = result.metrics[-1]
        print(
            f"epoch {last['epoch']}: train loss {last['train_loss']:.4f}, val loss {last['val_loss']:.4f}; "
            f"best epoch {result.best_epoch} (val loss {result.best_val_loss:.4f})",
            file=sys.stderr,
        )
    print(result.run_dir / "model.pt")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from demotape.trainer import export_onnx, export_torchscript

    if args.onnx is not None:
        report = export_onnx(args.checkpoint, args.onnx, force=args.force)
    else:
        report = export_torchscript(args.checkpoint, args.torchscript, force=args.force)
    print(f"{report.format}: max |export - torch| = {report.max_abs_diff:.2e}", file=sys.stderr)
    print(report.path)
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from demotape.lab import view

    save = args.save
    if save is None and not (args.spawn or args.serve):
        path = args.session
        save = path.parent / f"{path.name}.rrd" if path.is_dir() else path.with_suffix(".rrd")
    out = view(args.session, policy_path=args.policy, save=save, spawn=args.spawn, serve=args.serve)
    if out is not None:
        print(out)
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from demotape.player import ReplayConfig, replay

    from ._console import print_replay

    result = replay(ReplayConfig(tuple(args.sessions), args.policy, args.out, args.window, args.top, args.force))
    print_replay(result.report)
    for path in (result.report_path, result.rrd_path, result.mcap_path):
        print(path)
    return 0


def _cmd_deploy(args: argparse.Namespace) -> int:
    from demotape.lab import DeployConfig, LabError as PlayerError, deploy, load_poses
    from demotape.robot import workspace_path

    from ._console import print_deploy, stage_progress

    n_poses, trials = args.trials
    if args.robot != "sim" and (args.poses is not None or n_poses is not None or args.workers != 1):
        raise PlayerError("--poses, --trials POSESxN and --workers are for the sim; a real arm runs one trial")
    if n_poses is not None and n_poses != len(load_poses(args.poses)):
        raise PlayerError(f"--trials {n_poses}x{trials}: the pose set has {len(load_poses(args.poses))} poses")
    config = DeployConfig(
        policy=args.policy,
        out_dir=args.out,
        trials=trials,
        poses=args.poses,
        seed=args.seed,
        timeout_s=args.timeout,
        runtime=args.runtime,
        workspace=args.workspace,
        force=args.force,
        workers=args.workers,
        takeover=args.takeover,
        takeover_device=args.takeover_device,
        takeover_map=args.takeover_map,
        realtime=args.realtime,
        robot=args.robot,
        robot_config=args.robot_config,
        camera=args.camera,
    )
    if args.view != "none" and args.workers > 1:
        raise PlayerError("--view shows one trial at a time: use it with --workers 1")
    view = _live_view(args, "deploy", workspace_path(args.robot, args.robot_config, args.workspace, args.camera))
    with stage_progress(enabled=not args.quiet) as update:
        report = deploy(config, progress=update, observer=view)
    if view is not None:
        view.close()
    if report.get("success_judged") is False:
        for trial in report["trials"]:
            print(f"{trial['path']}: {trial['duration_s']:.1f} s, ended by {trial['ended']}, events "
                  f"{[e['kind'] for e in trial['events']] or 'none'}; {report['note']}", file=sys.stderr)  # fmt: skip
    else:
        print_deploy(report)
    print(args.out / "report.json")
    return 0


def _cmd_quickstart(args: argparse.Namespace) -> int:
    from demotape.lab import QuickstartConfig, quickstart

    config = QuickstartConfig(
        out_dir=args.out,
        minutes=args.minutes,
        image_size=args.image_size,
        epochs=args.epochs,
        seed=args.seed,
        force=args.force,
    )
    artifacts = quickstart(config, say=lambda line: print(line, file=sys.stderr))
    print("\nartifacts:")
    for a in artifacts:
        print(f"  {a.what}: {a.path}\n      {a.open_with}")
    return 0


_POSE_SETS = (("default", "success"), ("holdout", "held-out poses"))


def _cmd_experiment(args: argparse.Namespace) -> int:
    from demotape.lab import ExecutorConfig, ExperimentConfig, experiment

    executor = ExecutorConfig(args.executor, args.ray_address, args.workers, args.train_cpus, args.train_gpus)
    config = ExperimentConfig(
        out_dir=args.out,
        preset=args.preset,
        minutes=args.minutes,
        poses=args.poses,
        seed=args.seed,
        seeds=args.seeds,
        holdout_poses=None if args.holdout_poses == "none" else args.holdout_poses,
        holdout_minutes=args.holdout_minutes,
        dagger=args.dagger,
        dagger_trials=args.dagger_trials,
        dagger_minutes=args.dagger_minutes,
        correction_weight=args.correction_weight,
        executor=executor,
    )
    rows = experiment(config, say=lambda line: print(line, file=sys.stderr))
    for r in rows:
        rates = [f"{what} {100 * r[key]['success_rate_mean']:.0f}%" for key, what in _POSE_SETS if key in r]
        images = "" if r["images"] is None else f"{r['images']} images, "
        print(f"{r['name']}: {images}{', '.join(rates) or 'no result (results.md: failed tasks)'}")
    print(args.out / "results.md")
    return 0


def _library_errors() -> tuple[type[BaseException], ...]:
    from demotape.dataset import DatasetError
    from demotape.player import PlayerError
    from demotape.recorder import RecorderError
    from demotape.robot import RobotError
    from demotape.trainer import TrainerError

    return (DatasetError, PlayerError, RecorderError, RobotError, TrainerError, OSError)


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the CLI; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_ERROR
    # SIGTERM (a supervisor stopping us) ends a recording as cleanly as Ctrl-C does.
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except KeyboardInterrupt:
        print("demotape: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _library_errors() as err:
        if args.debug:
            traceback.print_exc()
        # One line whatever the message holds (a YAML or state-dict error quotes lines of its input).
        print(f"demotape {args.command}: error: {' '.join(str(err).split())}", file=sys.stderr)
        return EXIT_ERROR
