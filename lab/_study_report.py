"""The study's results files: results.json, results.md (tables; a staged task's success per stage too) and
success_vs_minutes.png."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic
from demotape.trainer import Recipe
from demotape.trainer.adapt import adapt_to_task

from ._dagger_report import dagger_lines, plot_dagger
from ._study_baseline import baseline_lines
from ._study_plot import plot_success
from .config import ExperimentConfig
from .presets import MEMBER_SEED_STEP, Preset, task_recipe
from .stats import interval_text, percent, share_percent

# Table I of Cosgun et al.; the paper's text gives success only as "lowest at 4 minutes, rising, 100% at 16 and 20".
PAPER_IMAGES: dict[float, int] = {4: 672, 8: 1306, 12: 1997, 16: 2686, 20: 3399}
PAPER_SUCCESS: dict[float, float] = {16: 1.0, 20: 1.0}


def in_study(ref: str, study: Path) -> str:
    """A path a study was given or wrote, as its results files hold it: relative to the study directory, so
    they read the same wherever the study is moved or copied (a name that is no path, a built-in task's or
    condition set's, as it is). A reader joins it to the study directory, `study / ref`, which leaves an
    absolute one, as results files held before, as it was."""
    is_path = ref.endswith(".toml") or "/" in ref
    return os.path.relpath(ref, study) if is_path else ref


def _relative_rows(rows: list[dict[str, Any]], study: Path) -> list[dict[str, Any]]:
    """`rows` (a shard's or a DAgger round's) with the policies they deployed relative to the study."""
    out = []
    for row in rows:
        row = dict(row)
        if "policy" in row:
            row["policy"] = in_study(row["policy"], study)
        if "seeds" in row:
            row["seeds"] = _relative_rows(row["seeds"], study)
        out.append(row)
    return out


RESULTS_VERSION = 2
"""results.json's format: 2 added `format_version`, `trials` (every deployed trial's outcome), `settings` as the
runs trained (the task's adaptations applied) and `asked` (the preset's where they differ), `timeout_s`, and
with `--rule` / `--baseline` `rule` and `baseline`; 1 had none of them."""

TRIAL_FIELDS = ("pose", "trial", "success", "final_offset_m", "time_to_goal_s", "stopped_at")


def trial_outcomes(shard: str, seed: int, key: str, report: dict[str, Any]) -> list[dict[str, Any]]:
    """One deployment's trials as results.json's `trials` rows: which shard, training seed, pose set (`poses`:
    "default", "holdout") and condition (`condition_set`, `condition`, under a condition set) they ran, and
    each trial's outcome. Any subset of a study can be recounted from them, and `compare` pairs them."""
    where: dict[str, Any] = {"shard": shard, "seed": seed}
    if key.startswith("conditions/"):
        where |= {"poses": "default", "condition_set": key.split("/", 1)[1]}
    else:
        where["poses"] = key
    rows = []
    for t in report["trials"]:
        row = {**where, **{f: t[f] for f in TRIAL_FIELDS if f in t}}
        if "condition" in t:
            row["condition"] = t["condition"]
        rows.append(row)
    return rows


def _minutes(value: float) -> int | float:
    return int(value) if float(value).is_integer() else value


def _success(cell: dict[str, Any] | None) -> str:
    """'pooled% (successes/trials, 95% interval; seeds min-max%)': the trials of every seed together, their
    Wilson interval (lab/stats.py), and the range of the seeds' own rates."""
    if cell is None:
        return "-"
    k, n = cell["successes"], cell["trials"]
    low, high = (share_percent(cell[f"success_rate_{end}"]) for end in ("min", "max"))
    seeds = f"seeds {low}" if low == high else f"seeds {low.rstrip('%')}-{high}"
    return f"{percent(k, n)} ({k}/{n}, 95% {interval_text(k, n)}; {seeds})"


def _per_seed(row: dict[str, Any], key: str) -> str:
    return " / ".join(f"{r[key]['successes']}/{r[key]['trials']}" for r in row["seeds"] if key in r) or "-"


def stage_table(times: dict[str, float]) -> list[str]:
    """Markdown lines: wall time per kind of stage (record, slice, train, deploy) and in all."""
    kinds: dict[str, list[float]] = {}
    for name, seconds in times.items():
        kinds.setdefault(name.split("/")[0], []).append(seconds)
    lines = ["| stage | runs | wall time (s) | share |", "|---|---|---|---|"]
    total = sum(times.values()) or 1.0
    for kind in ("record", "slice", "train", "deploy", "dagger-collect", "dagger-slice", "dagger-train"):
        if kind in kinds:
            t = sum(kinds[kind])
            lines.append(f"| {kind} | {len(kinds[kind])} | {t:.0f} | {100 * t / total:.0f}% |")
    lines.append(f"| **all** | {len(times)} | **{sum(times.values()):.0f}** ({sum(times.values()) / 60:.1f} min) | |")
    shared = sum(v for k, v in times.items() if k in ("record", "slice"))
    # Keys are train/SHARD/seed-N and deploy/SHARD/seed-N/POSES: a seed's own stages.
    seeds = sorted({k.split("/")[2] for k in times if k.count("/") >= 2}, key=lambda s: int(s.split("-")[1]))
    for seed in seeds:
        own = sum(v for k, v in times.items() if k.split("/")[2:3] == [seed])
        lines.append(f"| {seed} | | {own:.0f} + {shared:.0f} shared ({(own + shared) / 60:.1f} min) | |")
    return lines


def _as_trained(config: ExperimentConfig) -> tuple[Recipe, dict[str, Any]]:
    """The recipe as the trainer runs it on the study's task (`adapt_to_task`: the quarter turn off where the
    task rules it out, the mirror only where the goal is mirror-symmetric), and what the preset asked for where
    that differs (field -> the asked value)."""
    from demotape.robot import load_task

    recipe = config.settings().recipe
    trained, _ = adapt_to_task(recipe.train_config(Path(), Path()), load_task(config.task), lambda line: None)
    ran = {f: getattr(trained, f) for f in ("rotate90", "mirror", "augment") if hasattr(recipe, f)}
    asked = {f: getattr(recipe, f) for f, v in ran.items() if getattr(recipe, f) != v}
    return replace(recipe, **ran), asked


def _spatial_augmentations(config: ExperimentConfig) -> str:
    """The recipe's spatial augmentations as they were trained (`_as_trained`); the header says what was
    trained rather than name the recipe's settings."""
    trained, asked = _as_trained(config)
    out = ""
    turns = "quarter-turn augmentation"
    if trained.rotate90:
        out = f", {turns}"
    elif asked.get("rotate90"):
        out = f", no {turns} (the recipe's, off: the task rules it out)"
    if trained.mirror:
        out += ", mirror augmentation (the task's goal is mirror-symmetric)"
    if trained.augment:
        out += ", photometric augmentation"
    return out


def _wall_note(wall_s: float | None, seeds: int) -> list[str]:
    """Under the stage table: this run's wall clock, command to results, and per training seed."""
    if wall_s is None:
        return []
    per = f", {wall_s / 60 / seeds:.1f} min a training seed" if seeds > 1 else ""
    return [
        "",
        f"This run took {wall_s / 60:.1f} min of wall clock, from the command to these results{per} (a resumed "
        "study's earlier runs are not counted; the stage seconds above are).",
    ]


def _overlap_note(config: ExperimentConfig) -> list[str]:
    """Under the stage table where tasks ran in worker processes: there its seconds overstate the wall clock."""
    if config.executor.inline():
        return []
    return [
        "",
        "The tasks ran in worker processes: a deployment's time is its trials' summed, and stages ran side by "
        "side, so these seconds add up to more than the study's wall clock.",
    ]


def _policy_kind(s: Preset) -> str:
    """What each training seed deploys, as the header says it."""
    if s.members == 1:
        return f"{s.checkpoint} epoch's weights"
    return (
        f"an ensemble: the mean twist of {s.members} runs' {s.checkpoint}-epoch weights, trained with the seed "
        f"and the seed + {', + '.join(str(MEMBER_SEED_STEP * k) for k in range(1, s.members))}"
    )


def _pose_count(config: ExperimentConfig) -> int:
    from demotape.robot import load_task

    from .poses import load_poses

    return len(load_poses(config.poses, load_task(config.task)))


def _stall(config: ExperimentConfig) -> str:
    if config.stall_s is None:
        return " (each failed trial run to its timeout)"
    return f" (a trial at rest {config.stall_s:g} s away from the goal ends there as a failure)"


def _pairs(fields: dict[str, Any]) -> str:
    return ", ".join(f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in fields.items())


def _changed(config: ExperimentConfig) -> str:
    """The header's note of the preset fields the task's recipe and the study (`--set`) changed, or nothing."""
    out = ""
    recipe = task_recipe(config.task)
    if recipe:
        out = f" The task's recipe ([recipe] in its spec) changes the {config.preset} preset: {_pairs(recipe)}."
    if config.overrides:
        also = " and the task" if recipe else ""
        out += f" Changed from the {config.preset} preset{also}: {_pairs(config.overrides)}."
    return out


def write_results(
    config: ExperimentConfig,
    rows: list[dict[str, Any]],
    times: dict[str, float],
    dagger: list[dict[str, Any]] | None = None,
    failures: list[dict[str, str]] | None = None,
    condition_sets: list[dict[str, Any]] | None = None,
    wall_s: float | None = None,
    trials: list[dict[str, Any]] | None = None,
    rule: dict[str, Any] | None = None,
    baseline: dict[str, Any] | None = None,
) -> None:
    """Writes out_dir/results.json, results.md and success_vs_minutes.png (each atomically); with DAgger
    rounds, their table in results.md and dagger_vs_bc.png; `failures` are the tasks that failed on a worker
    ({"task", "error"}), listed in both; `condition_sets` (`_study_conditions.check_conditions`) get a table
    each in results.md and their entry in results.json (and a curve in the plot); `wall_s` is this run's wall
    clock, from the command to its results (a resumed study's earlier runs are not in it); `trials` every
    deployed trial's outcome (`trial_outcomes`); `rule` the decision rule as stored and `baseline` the
    comparison with the baseline study (lab/_study_baseline.py), each a section. The paths in them are
    relative to the study directory (`in_study`)."""
    out = config.out_dir
    task = in_study(config.task, out)
    sets = [{**c, "ref": in_study(c["ref"], out)} for c in condition_sets or []]
    results = _results_json(config, task, rows, times, dagger, failures, sets, wall_s, trials)
    if rule is not None:
        results["rule"] = rule
    if baseline is not None:
        baseline = {**baseline, "study": in_study(baseline["study"], out)}
        results["baseline"] = baseline
    write_text_atomic(out / "results.json", json.dumps(results, indent=2) + "\n")
    lines = [
        *_header_lines(config, task),
        *_shard_lines(rows),
        "",
        "The paper reports success lowest at 4 minutes, rising with demo time, and 100% at 16 and 20.",
        *_stage_lines(rows),
        *_condition_lines(config, rows, sets),
        *(dagger_lines(rows, dagger, config.correction_weight) if dagger else []),
        *baseline_lines(baseline, rule),
        "",
        *_failure_lines(failures or []),
        "## Where the time went",
        "",
        *stage_table(times),
        *_overlap_note(config),
        *_wall_note(wall_s, len(config.train_seeds())),
        "",
        "",  # a blank line after the table: notes appended below it stay out of it
    ]
    write_text_atomic(out / "results.md", "\n".join(lines))
    plot_success(config, rows, PAPER_SUCCESS)
    if dagger:
        plot_dagger(out, rows, dagger)


def _results_json(
    config: ExperimentConfig,
    task: str,
    rows: list[dict[str, Any]],
    times: dict[str, float],
    dagger: list[dict[str, Any]] | None,
    failures: list[dict[str, str]] | None,
    sets: list[dict[str, Any]],
    wall_s: float | None,
    trials: list[dict[str, Any]] | None,
) -> dict[str, Any]:
    """results.json's content, its paths relative to the study directory."""
    out = config.out_dir
    trained, asked = _as_trained(config)
    results = {
        "format_version": RESULTS_VERSION,
        "task": task,
        "preset": config.preset,
        "settings": replace(config.settings(), recipe=trained).to_dict(),
        "asked": asked,
        "task_recipe": task_recipe(config.task),
        "seeds": config.train_seeds(),
        "trials_per_pose": config.trials,
        "timeout_s": config.timeout_s,
        "stall_s": config.stall_s,
        "rows": _relative_rows(rows, out),
        "stage_seconds": times,
        "wall_clock_s": None if wall_s is None else round(wall_s, 1),
        "failures": failures or [],
        "trials": trials or [],
    }
    if sets:  # left out without them: a study without conditions writes what it did before them
        results["condition_sets"] = sets
    if dagger:
        results["dagger"] = _relative_rows(dagger, out)
        results["correction_weight"] = config.correction_weight
    return results


def _header_lines(config: ExperimentConfig, task: str) -> list[str]:
    """results.md's title and the paragraph saying how the study was run."""
    s = config.settings()
    r = s.recipe
    seeds = config.train_seeds()
    return [
        f"# demotape experiment ({config.preset} preset, task {task})",
        "",
        f"Scripted teacher in the MuJoCo sim (DART push {s.perturb:g} of full stick); {r.image_size} px, ResNet-18 "
        f"width {r.base_width}, output stride {r.output_stride}, {r.epochs} epochs, {r.precision}"
        f"{_spatial_augmentations(config)}; slices at {s.fps:g} images per second of "
        f"recorded time; each policy ({_policy_kind(s)}) deployed from {_pose_count(config)} start poses x "
        f"{config.trials} trials{_stall(config)}. {len(seeds)} training seed{'s' if len(seeds) > 1 else ''} per shard "
        f"({', '.join(map(str, seeds))}); success is every seed's trials pooled, with its 95% Wilson interval "
        f"and the range of the seeds' own rates.{_changed(config)}",
        "",
    ]


def _shard_lines(rows: list[dict[str, Any]]) -> list[str]:
    """results.md's Table I: per shard, its images and success beside the paper's."""
    lines = [
        "| training set | demo time (min) | images | paper images | success, default poses | per seed | "
        "success, held-out poses | per seed | paper success |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        m = _minutes(r["minutes"])
        paper = PAPER_SUCCESS.get(float(m))
        images = "-" if r["images"] is None else r["images"]  # None: its slicing failed
        lines.append(
            f"| {r['name']} | {m} | {images} | {PAPER_IMAGES.get(float(m), '-')} | "
            f"{_success(r.get('default'))} | {_per_seed(r, 'default')} | "
            f"{_success(r.get('holdout'))} | {_per_seed(r, 'holdout')} | "
            f"{'-' if paper is None else f'{100 * paper:.0f}%'} |"
        )
    return lines


def _stage_lines(rows: list[dict[str, Any]]) -> list[str]:
    """results.md's table of a staged task: per shard and pose set, the success of each stage (its goal held,
    after the stages before it) and of every stage (the overall success); nothing without stages."""
    staged = [r for r in rows if r.get("stages")]
    if not staged:
        return []
    names = list(dict.fromkeys(n for r in staged for cells in r["stages"].values() for n in cells))
    lines = [
        "",
        "## Success per stage",
        "",
        "The share of trials whose stage's goal held, after the stages before it, pooled over the seeds with its "
        "95% interval and the seeds' range; a trial succeeds when every stage's has (the success above).",
        "",
        f"| training set | demo time (min) | poses | {' | '.join(names)} | every stage |",
        "|---|---|---|" + "---|" * (len(names) + 1),
    ]
    for r in staged:
        for key, label in (("default", "default"), ("holdout", "held-out")):
            cells = r["stages"].get(key)
            if cells is None:
                continue
            per = " | ".join(_success(cells.get(n)) for n in names)
            lines.append(f"| {r['name']} | {_minutes(r['minutes'])} | {label} | {per} | {_success(r.get(key))} |")
    return lines


def _condition_lines(
    config: ExperimentConfig,
    rows: list[dict[str, Any]],
    sets: list[dict[str, Any]],
) -> list[str]:
    """results.md's table per condition set: a shard per line, the unchanged scene's success (default poses)
    beside each condition's and all of them together."""
    lines: list[str] = []
    shown = ", ".join(f"{m:g}" for m in config.holdout_minutes)
    for s in sets:
        names = [c["name"] for c in s["conditions"]]
        lines += [
            "",
            f"## Success under the condition set `{s['name']}`",
            "",
            f"The policies of the {shown}-minute shards deployed again from the default poses x {config.trials} "
            f"trials under each condition of `{s['ref']}`, one condition at a time (unchanged scene: the default "
            "poses' column above); success pooled over the seeds, its 95% interval and the seeds' range. A "
            "held-out set is never used to choose anything.",
            "",
            f"| training set | demo time (min) | unchanged scene | {' | '.join(names)} | all conditions |",
            "|---|---|---|" + "---|" * (len(names) + 1),
        ]
        for r in rows:
            cell = r.get("conditions", {}).get(s["name"])
            if cell is None:
                continue
            per = [_success(cell["per_condition"].get(n)) for n in names]
            lines.append(
                f"| {r['name']} | {_minutes(r['minutes'])} | {_success(r.get('default'))} | {' | '.join(per)} | "
                f"{_success(cell['overall'])} |"
            )
        lines += ["", "| condition | what |", "|---|---|"]
        lines += [f"| {c['name']} | {c['description'].replace('|', '/')} |" for c in s["conditions"]]
    return lines


def _failure_lines(failures: list[dict[str, str]]) -> list[str]:
    if not failures:
        return []
    lines = [
        "## Tasks that failed",
        "",
        "Each failed twice on a worker; the cells they feed are missing above. A rerun of the same command runs "
        "them again.",
        "",
        "| task | error |",
        "|---|---|",
    ]
    lines += [f"| {f['task']} | {f['error'].replace('|', '/')} |" for f in failures]
    return [*lines, ""]
