"""A lever study against its baseline (`experiment --baseline DIR`, `--rule FILE`): the rule taken before the
first stage, the comparison after the last, and results.md's section of them."""

from __future__ import annotations

from typing import Any

from ._compare_read import read_source
from .compare import compare
from .config import STAGES, CompareConfig, ExperimentConfig
from .errors import LabError
from .rule import RULE_JSON, decide, load_rule, store_rule, stored_rule


def take_rule(config: ExperimentConfig) -> dict[str, Any] | None:
    """The study's rule as stored before anything runs (rule.json; None without `--rule`), and the baseline
    checked to read.

    Raises:
        LabError: a rule file that does not read, a rule other than the one the study began under, or a
            baseline that is no study or deploy run.
    """
    if config.baseline is not None:
        read_source(config.baseline)  # refused now, not after hours of training
    if config.rule is None:
        return None
    rule = load_rule(config.rule)
    if (config.out_dir / STAGES).exists() and not (config.out_dir / RULE_JSON).exists():
        raise LabError(
            f"study {config.out_dir} began without a rule; a rule must come before the study's first stage: "
            "start a new study with --rule"
        )
    return store_rule(config.out_dir, rule)


def against_baseline(config: ExperimentConfig, rule: dict[str, Any] | None) -> dict[str, Any] | None:
    """results.json's `baseline` entry: the comparison of this study (B) with the baseline (A) on every
    trial both ran, and the rule's decision; where they cannot be paired, compare's reason (None: no
    baseline). Run once this study's results.json is written: compare reads it."""
    if config.baseline is None:
        return None
    entry: dict[str, Any] = {"study": str(config.baseline)}
    try:
        entry["comparison"] = compare(CompareConfig(config.baseline, config.out_dir)).to_dict()
        if rule is not None:
            entry["decision"] = decide(stored_rule(rule), config.baseline, config.out_dir).to_dict()
    except LabError as err:
        entry["error"] = str(err)
    return entry


def baseline_lines(entry: dict[str, Any] | None, rule: dict[str, Any] | None) -> list[str]:
    """results.md's section: the rule (when it was stored), the verdict pooled and per shard, the decision."""
    lines: list[str] = []
    if rule is not None:
        lines += [
            "",
            "## The decision rule",
            "",
            f"Stored {rule['stored_at']} before the study's first stage (rule.json, sha256 {rule['sha256'][:12]}): "
            f"{stored_rule(rule).words()}.",
        ]
    if entry is None:
        return lines
    lines += ["", f"## Against the baseline `{entry['study']}`", ""]
    if "error" in entry:
        return [*lines, f"Not comparable: {entry['error']}."]
    c = entry["comparison"]
    lines += [
        f"`demotape compare {entry['study']} .` in the study's directory (A the baseline, B this study), "
        f"{'paired trial by trial' if c['paired'] else 'from counts, unpaired'}:",
        "",
        "| shard | baseline (A) | this study (B) | only A | only B | B - A (interval) | McNemar p | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [_measure_line(m) for m in (*c["shards"], c["overall"])]
    if c["notes"]:
        lines += ["", *(f"Note: {note}." for note in c["notes"])]
    if "decision" in entry:
        d = entry["decision"]
        lines += ["", f"**Decision: {'adopt' if d['adopt'] else 'do not adopt'}** ({d['rule']}: {d['sentence']})."]
    return lines


def _measure_line(m: dict[str, Any]) -> str:
    a, b = m["a"], m["b"]
    pairs = m["pairs"]
    only = ("-", "-") if pairs is None else (str(pairs["only_a"]), str(pairs["only_b"]))
    p = "-" if m["mcnemar_p"] is None else f"{m['mcnemar_p']:.3g}"
    diff = f"{100 * m['difference']:+.1f} ({100 * m['low']:+.1f} to {100 * m['high']:+.1f})"
    label = "all, pooled" if m["label"] == "all" else m["label"]
    return (
        f"| {label} | {a['successes']}/{a['trials']} | {b['successes']}/{b['trials']} | {only[0]} | {only[1]} | "
        f"{diff} | {p} | {m['sentence']} |"
    )
