"""`demotape deploy`, `quickstart`, `experiment`, `advise`, `compare` (cli/compare.py): closed-loop trials, the whole
pipeline, the paper's study, the learner, two recipes told apart."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from demotape.lab.config import TAKEOVERS, DeployConfig, ExperimentConfig, LearnConfig, QuickstartConfig
from demotape.lab.errors import LabError
from demotape.lab.executor.jobs import EXECUTORS, ExecutorConfig
from demotape.lab.presets import PRESETS, parse_overrides
from demotape.lab.stall import STALL_DEG, STALL_M

from . import compare
from ._fields import TASK_SPEC, Flag, add_flags, positive_float, values
from .recorder import add_view_mode_arguments, live_view
from .robot import ROBOT_FLAGS, WORKSPACE


def _overrides(text: str) -> dict[str, Any]:
    """`--set FIELD=VALUE,...` (lab.presets.parse_overrides), its refusals as argparse's one-line usage errors."""
    try:
        return parse_overrides(text)
    except LabError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _stall(text: str) -> float | None:
    """`--stall 5` -> 5.0 s; `--stall none` -> None (every trial runs to its goal or timeout)."""
    if text.lower() in ("none", "off"):
        return None
    return positive_float(text)


STALL = Flag(
    "stall_s",
    "--stall",
    parse=_stall,
    metavar="S|none",
    help=f"end a sim trial as a failure once its camera has stood still (under {STALL_M * 1000:g} mm, "
    f"{STALL_DEG:g} degree) for S seconds "
    "away from the goal, where a static scene and a policy of the image keep it (lab/stall.py); none runs "
    "every trial to its goal or --timeout",
)


def _trials(text: str) -> tuple[int | None, int]:
    """`9x2` -> (9, 2): poses x trials per pose; a bare `2` means 2 trials of every pose."""
    try:
        if "x" in text:
            poses, trials = text.lower().split("x")
            return int(poses), int(trials)
        return None, int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected POSESxTRIALS like 9x2, got {text!r}") from None


DEPLOY = (
    Flag("policy", "policy", metavar="RUN/model.pt"),
    Flag("out_dir", "--out", metavar="DIR"),
    Flag(
        "trials",
        parse=_trials,
        convert=lambda given: given[1] if isinstance(given, tuple) else given,  # the default is the field's int
        metavar="POSESxN",
        help="trials per start pose: N, or POSESxN to check the pose set has POSES poses too (the cup's default: 9x2)",
    ),
    Flag("task", metavar=TASK_SPEC),
    Flag("force_task"),
    Flag("poses", metavar="SET|FILE"),
    Flag("conditions", metavar="NAME|FILE"),
    WORKSPACE,
    Flag("seed"),
    Flag("timeout_s", "--timeout", metavar="S"),
    STALL,
    Flag("runtime", choices=("auto", "onnxruntime", "torch")),
    Flag("workers", metavar="N"),
    Flag("chunk_execution"),
    Flag("open_loop_steps", metavar="N"),
    Flag("ensemble_m", metavar="M"),
    Flag("takeover", choices=TAKEOVERS[1:]),
    Flag("takeover_device", metavar="NAME"),
    Flag("takeover_map", metavar="TOML"),
    Flag("realtime"),
    Flag("force"),
    *ROBOT_FLAGS,
)
QUICKSTART = (
    Flag("out_dir", "--out", metavar="DIR"),
    Flag("minutes", parse=positive_float),
    Flag("image_size"),
    Flag("epochs"),
    Flag("seed"),
    Flag("task", metavar=TASK_SPEC),
    Flag("force"),
)
EXPERIMENT = (
    Flag("out_dir", "--out", metavar="DIR"),
    Flag("preset", choices=tuple(PRESETS)),
    Flag("minutes", metavar="M,M,..."),
    Flag("task", metavar=TASK_SPEC),
    Flag("poses", metavar="SET|FILE"),
    Flag("holdout_poses", metavar="SET|FILE", convert=lambda v: None if v == "none" else v),
    Flag("holdout_minutes", metavar="M,M,..."),
    Flag("conditions", metavar="SET|FILE,..."),
    Flag(
        "trials",
        metavar="N",
        help="trials per start pose (and condition), each with its own start noise: the paper's protocol is 2; "
        "more tell apart two recipes that both rarely fail",
    ),
    STALL,
    Flag(
        "overrides",
        "--set",
        parse=_overrides,
        metavar="FIELD=VALUE,...",
        help="preset fields to change, the recipe's (augment, epochs, image_size, mirror, ...) or the study's "
        "(fps, perturb, checkpoint, members: runs per training seed deployed as one ensemble), over the task's own "
        "[recipe]: one lever measured against the preset; "
        "results.md names them",
    ),
    Flag("seed"),
    Flag("seeds", metavar="N"),
    Flag("dagger", metavar="N"),
    Flag("dagger_trials", metavar="T"),
    Flag("dagger_minutes", metavar="M,M,..."),
    Flag("correction_weight", metavar="W"),
    Flag("baseline", metavar="DIR"),
    Flag(
        "rule",
        metavar="FILE",
        help='a decision rule (TOML: adopt_if = "better" or "no worse", and the minutes, poses and conditions '
        "that decide; docs/lab.md, 'Comparing two recipes'), stored in the study before its first stage and "
        "applied against --baseline in results.md",
    ),
)
ADVISE = (
    Flag("out_dir", "--out", metavar="DIR"),
    Flag("every_minutes", "--every", parse=positive_float, metavar="M"),
    Flag("until_minutes", "--until", parse=positive_float, metavar="M"),
    Flag("epochs", metavar="N"),
    Flag("preset", choices=tuple(PRESETS)),
    Flag("estimate"),
    Flag("trials", metavar="N"),
    Flag("poses", metavar="SET|FILE"),
    Flag("success", parse=positive_float, metavar="F"),
    Flag("stable", metavar="N"),
    Flag(
        "overrides",
        "--set",
        parse=_overrides,
        metavar="FIELD=VALUE,...",
        help="preset fields to change, as `experiment --set` (the recipe's or the slice rate)",
    ),
    Flag("timeout_s", "--timeout", metavar="S"),
    Flag("workers", metavar="N"),
    Flag("seed"),
    Flag("force"),
)
EXECUTOR = (
    Flag("kind", "--executor", choices=EXECUTORS),
    Flag("address", "--ray-address", metavar="ADDR"),
    Flag("workers", metavar="N"),
    Flag("train_cpus", metavar="N"),
    Flag("train_gpus", metavar="N"),
)


def register(sub: Any) -> None:
    """Adds the lab's commands."""
    _add_deploy(sub)
    _add_quickstart(sub)
    _add_experiment(sub)
    _add_advise(sub)
    compare.register(sub)


def _add_deploy(sub: Any) -> None:
    """`deploy`: closed-loop trials of a policy, in the sim or on a real arm, with the live view."""
    p = sub.add_parser(
        "deploy",
        help="closed-loop deployment of a policy in the sim (the paper's protocol)",
        description="Runs the policy in closed loop at 30 Hz of session clock: image -> policy -> t_network; "
        "t_final = t_network + t_safety, clamped to the speed limits, in its task's scene (the task it was "
        "trained on unless --task says another). The task's targets stand where its spec puts them; each start "
        "pose of the task's pose set (--poses: default, holdout or a file; the cup's has 9: 5 close, 4 further) "
        "x --trials trials, seeded so a pose's trials differ. Success = the task's goal test held within "
        "--timeout. Every trial is recorded as a deploy session; DIR/report.json and a table give the success "
        "rate and time to goal per pose and overall. With --robot ur, one trial runs on the real arm from "
        "wherever it stands (no start poses, no sim scene) until --timeout or Ctrl-C; at a terminal the "
        "operator then says whether it reached the goal (y/n, Enter: not judged), which goes into the session "
        "and the report.",
    )
    add_flags(p, DeployConfig, DEPLOY)
    add_view_mode_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_deploy)


def _add_quickstart(sub: Any) -> None:
    """`quickstart`: the whole pipeline on the sim default."""
    p = sub.add_parser(
        "quickstart",
        help="the whole pipeline on the sim default: record, slice, train, deploy, replay, view",
        description="Records a few minutes of scripted demonstrations, slices one shard, trains a short CPU run, "
        "deploys 3 closed-loop trials, replays the policy against the teacher and logs it all to Rerun; prints "
        "each artifact's path and how to open it. A few minutes on a 2-core CPU.",
    )
    add_flags(p, QuickstartConfig, QUICKSTART)
    p.set_defaults(func=_quickstart)


def _add_experiment(sub: Any) -> None:
    """`experiment`: the paper's study for a task, with the executor's flags."""
    p = sub.add_parser(
        "experiment",
        help="the paper's whole study in the sim, for any task (record, slice, train, deploy, results)",
        description="Records 20 minutes of demonstrations of a task (--task, default the paper's cup), slices "
        "TASK-4 ... TASK-20, trains one policy per shard and seed, deploys each from the task's default poses x 2 "
        "trials (the 16- and 20-minute ones also from its held-out poses and, with --conditions, under each "
        "condition of the given condition sets), and "
        "writes DIR/results.md (the Table I analog, success per shard pooled over the seeds with its 95% interval "
        "and the seeds' range, beside the paper's, the wall time of each stage; with --baseline, compare's "
        "verdict), results.json and success_vs_minutes.png. Resumable: a rerun skips "
        "finished stages. Reproducible: the same command and --seed give the same study, trial for trial.",
    )
    add_flags(p, ExperimentConfig, EXPERIMENT)
    add_flags(p, ExecutorConfig, EXECUTOR)
    p.set_defaults(func=_experiment)


def _add_advise(sub: Any) -> None:
    """`advise`: the learner over finished recordings, and where it says enough."""
    p = sub.add_parser(
        "advise",
        help="how many demo minutes were enough: a learning curve over recordings and where to stop",
        description="Runs the learner of `record --learn` over finished recordings: a checkpoint every --every "
        "demo minutes (the nested shards `slice` would cut), each policy continuing the last for --epochs "
        "epochs, its validation loss on held-back demos and, with --estimate (the sim), its success from the "
        "task's pose set x --trials with a 90% interval; then the advice at each checkpoint ('keep going' / "
        "'enough', with the reason) and the first checkpoint at which it said enough. Every checkpoint is a "
        "run directory (DIR/runs/TASK-M) that deploy, replay and export take; DIR/learn.json holds the curve.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  demotape advise recordings/teleop-*.mcap --out advice          the curve, and where it says enough\n"
        "  demotape advise recordings/*.mcap --out advice --json          checkpoints and enough_at_minutes\n"
        "  demotape advise real/*.mcap --out advice --no-estimate         no sim: the validation curve alone\n",
    )
    p.add_argument("sessions", nargs="+", type=Path, metavar="SESSION.mcap")
    add_flags(p, LearnConfig, ADVISE)
    p.add_argument("--json", action="store_true", help="print learn.json's content instead of the table")
    p.set_defaults(func=_advise)


def _deploy(args: argparse.Namespace) -> int:
    from demotape._console import print_deploy, stage_progress
    from demotape.lab import LabError, deploy
    from demotape.robot import workspace_path

    config = DeployConfig(**values(args, DeployConfig))
    n_poses = args.trials[0] if isinstance(args.trials, tuple) else None
    if config.robot != "sim" and (config.poses is not None or n_poses is not None or config.workers != 1):
        raise LabError("--poses, --trials POSESxN and --workers are for the sim; a real arm runs one trial")
    if args.view != "none" and config.workers > 1:
        raise LabError("--view shows one trial at a time: use it with --workers 1")
    workspace = workspace_path(config.robot, config.robot_config, config.workspace, config.camera)
    view = live_view(args, "deploy", workspace, config.task)
    with stage_progress(enabled=not args.quiet) as update:
        judge = _ask_operator if config.robot != "sim" and sys.stdin.isatty() else None
        report = deploy(config, progress=update, observer=view, expect_poses=n_poses, judge=judge)
    if view is not None:
        view.close()
    if report.get("success_judged") is False:
        for trial in report["trials"]:
            print(f"{trial['path']}: {trial['duration_s']:.1f} s, ended by {trial['ended']}, events "
                  f"{[e['kind'] for e in trial['events']] or 'none'}; {report['note']}", file=sys.stderr)  # fmt: skip
    else:
        print_deploy(report)
    print(config.out_dir / "report.json")
    return 0


def _ask_operator() -> bool | None:
    """The operator's judgement of a real-arm trial: reached the task's goal or not (Enter: not judged)."""
    while True:
        answer = input("Did the arm reach the task's goal? [y]es / [n]o / Enter: not judged: ").strip().lower()
        if answer in ("", "y", "yes", "n", "no"):
            return None if not answer else answer.startswith("y")


def _quickstart(args: argparse.Namespace) -> int:
    from demotape.lab import quickstart

    artifacts = quickstart(
        QuickstartConfig(**values(args, QuickstartConfig)), say=lambda line: print(line, file=sys.stderr)
    )
    print("\nartifacts:")
    for a in artifacts:
        print(f"  {a.what}: {a.path}\n      {a.open_with}")
    return 0


_POSE_SETS = (("default", "success"), ("holdout", "held-out poses"))


def _experiment(args: argparse.Namespace) -> int:
    from demotape.lab import experiment

    executor = ExecutorConfig(**values(args, ExecutorConfig))
    config = ExperimentConfig(**values(args, ExperimentConfig), executor=executor)
    from demotape.lab.stats import rate

    rows = experiment(config, say=lambda line: print(line, file=sys.stderr))
    for r in rows:
        rates = [f"{what} {rate(r[key]['successes'], r[key]['trials'])}" for key, what in _POSE_SETS if key in r]
        rates += [
            f"conditions {name} {rate(cell['overall']['successes'], cell['overall']['trials'])}"
            for name, cell in r.get("conditions", {}).items()
        ]
        images = "" if r["images"] is None else f"{r['images']} images, "
        print(f"{r['name']}: {images}{', '.join(rates) or 'no result (results.md: failed tasks)'}")
    print(config.out_dir / "results.md")
    return 0


def _advise(args: argparse.Namespace) -> int:
    import json

    from demotape.lab.learn import LEARN_JSON, advise_sessions

    config = LearnConfig(**values(args, LearnConfig))
    say = (lambda line: None) if args.json else (lambda line: print(line, file=sys.stderr))
    report = advise_sessions(list(args.sessions), config, say=say)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    enough = report["enough_at_minutes"]
    where = "never said enough" if enough is None else f"enough at {enough:g} demo minutes"
    print(f"{report['task']}: {len(report['checkpoints'])} checkpoints; {where}", file=sys.stderr)
    print(config.out_dir / LEARN_JSON)
    return 0
