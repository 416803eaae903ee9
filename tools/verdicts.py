"""compare's verdict on every lever decision of docs/results/varied/ and docs/results/tasks/: the two committed
studies each decision chose between, read as `demotape compare A B` reads them.

    python tools/verdicts.py [--page varied|tasks] [--json]

A is the recipe a lever was measured against, B the lever. Each decision lists the measures its rule read, the one
it rested on first (cup-varied's rule: a gain under the default conditions without a loss on the unchanged scene;
the shelf's and the mug's: the default poses, the held-out poses choosing nothing). A screen stopped after seed 0
(or seed 1) is read against the same seeds of its pair (`--seeds`), as the pages paired them. The committed studies
kept only counts, so every verdict here is compare's count-level one (unpaired, no McNemar): weaker than a paired
comparison of the same trials would be.

A decision is *supported* where the measure it rested on shows the difference it acted on (B better for a lever
adopted, A better for one not adopted), *within noise* where it shows no difference, *contradicted* where it shows
the opposite, and *not comparable* where compare refuses the pair (its one-line reason is printed).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from demotape.lab.compare import A_BETTER, B_BETTER, NO_DIFFERENCE, compare
from demotape.lab.config import CompareConfig
from demotape.lab.errors import LabError

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"


@dataclass(frozen=True)
class Selection:
    """Which trials a measure reads (compare's --poses and --conditions)."""

    label: str
    poses: str | None
    conditions: str | None


CONDITIONS = Selection("default conditions", None, "default")
UNCHANGED = Selection("unchanged scene", "default", "none")
DEFAULT_POSES = Selection("default poses", "default", "none")
HELDOUT_POSES = Selection("held-out poses", "holdout", "none")


@dataclass(frozen=True)
class Measure:
    """A against B on one selection; `a` and `b` are folders under docs/results/<page>/."""

    a: str
    b: str
    selection: Selection
    seeds: tuple[int, ...] | None = None


@dataclass(frozen=True)
class Decision:
    """A lever decision as its page states it: adopted or not, and the measures its rule read (the first is the one
    it rested on)."""

    page: str
    lever: str
    adopted: bool
    measures: tuple[Measure, ...]


def _varied(lever: str, adopted: bool, a: str, b: str, first: Selection = CONDITIONS, **kw: Any) -> Decision:
    """A cup-varied decision read under the default conditions and on the unchanged scene, `first` first."""
    second = UNCHANGED if first is CONDITIONS else CONDITIONS
    return Decision("varied", lever, adopted, (Measure(a, b, first, **kw), Measure(a, b, second, **kw)))


def _tasks(lever: str, adopted: bool, a: str, b: str, **kw: Any) -> Decision:
    """A mug or shelf decision read on the default poses, and on the held-out poses that chose nothing."""
    return Decision("tasks", lever, adopted, (Measure(a, b, DEFAULT_POSES, **kw), Measure(a, b, HELDOUT_POSES, **kw)))


def _split(lever: str, adopted: bool, a: tuple[str, str], b: tuple[str, str]) -> Decision:
    """A 3-seed cup-varied decision whose side was committed as two folders, seeds 0-1 and seed 2: each part read
    apart, the seeds 0-1 under the default conditions first."""
    parts = (((0, 1), a[0], b[0]), ((2,), a[1], b[1]))
    measures = tuple(Measure(x, y, sel, seeds) for sel in (CONDITIONS, UNCHANGED) for seeds, x, y in parts)
    return Decision("varied", lever, adopted, measures)


_NORM, _NORM2 = "varied-input-norm", "varied-input-norm-seed2"  # input normalisation's seeds 0-1 and seed 2
_MIRROR, _REDRAW = "varied-mirror", "varied-mirror-redraw"
_DOWN, _LINEAR = "varied-mirror-down-input", "varied-mirror-down-linear"
_LINEAR_REDRAW, _T6 = "varied-down-linear-redraw", "varied-redraw-trials-6"
DECISIONS = (
    _varied("+ photometric augmentation (seed 0)", False, "varied-demos", "varied-augment"),
    _varied("+ a new scene every 0.5 s, alone (seed 0)", False, "varied-demos", "varied-redraw"),
    _varied(
        "+ input normalisation, first reading (seed 0; reversed over 3 seeds)", False, "varied-demos", _NORM, seeds=(0,)
    ),
    _split("input normalisation over 3 seeds (the recipe's base)", True, ("varied-demos-3seeds",) * 2, (_NORM, _NORM2)),
    _split("+ mirror augmentation", True, (_NORM, _NORM2), (_MIRROR, _MIRROR)),
    _varied("+ a new scene every 0.5 s, on the mirror's recipe", False, _MIRROR, _REDRAW, UNCHANGED),
    _varied("the redraw with 30 epochs (seed 0)", False, _REDRAW, "varied-mirror-redraw-e30", UNCHANGED, seeds=(0,)),
    _varied("+ channel shuffle", False, _MIRROR, "varied-mirror-channel-shuffle"),
    _varied("128 px, not 96 (seed 0)", False, _MIRROR, "varied-mirror-128px", seeds=(0,)),
    _varied("+ down input", True, _MIRROR, _DOWN),
    _varied(
        "+ the linear path grown from zero (seed 0)", False, _DOWN, "varied-mirror-down-linear-from-zero", seeds=(0,)
    ),
    _varied("+ the linear path started at the least-squares fit", True, _DOWN, _LINEAR),
    _varied("+ a new scene every 0.5 s, on the linear path's recipe", True, _LINEAR, _LINEAR_REDRAW),
    _varied("+ 30 epochs, on the redraw", False, _LINEAR_REDRAW, "varied-redraw-e30"),
    _varied(
        "1-4 distractors, not 0-3 (seed 0)", False, _LINEAR_REDRAW, "varied-distractors-1-4", UNCHANGED, seeds=(0,)
    ),
    _varied("start tilts spread 12° (seeds 0-1)", False, _LINEAR_REDRAW, "varied-tilt-jitter-12", seeds=(0, 1)),
    _varied(
        "start tilts spread 12°, 6 trials a pose (seeds 0-1)",
        False,
        _T6,
        "varied-tilt-jitter-12-trials-6",
        seeds=(0, 1),
    ),
    _varied("start tilts spread 8°, 6 trials a pose (seed 0)", False, _T6, "varied-tilt-jitter-8-trials-6", seeds=(0,)),
    _varied("two runs per training seed, one policy (6 trials a pose)", True, _T6, "varied-members-2-trials-6"),
    _tasks("mug: mirror", True, "mug-without-mirror", "mug"),
    _tasks("shelf: mirror", True, "shelf-without-mirror", "shelf"),
    _tasks("shelf: demo starts to 22 cm", False, "shelf-without-mirror", "shelf-wide-starts"),
    _tasks("shelf: 30 epochs (seed 0)", False, "shelf", "shelf-epochs30", seeds=(0,)),
    _tasks("shelf: DART push 0.5", False, "shelf", "shelf-dart05"),
    _tasks("shelf: down input (seed 0)", False, "shelf", "shelf-down-input", seeds=(0,)),
    _tasks(
        "shelf: down input with its quadratic path (seeds 0-1)", False, "shelf", "shelf-down-quadratic", seeds=(0, 1)
    ),
    _tasks("shelf: the crate moved between every two demos (3 seeds)", False, "shelf", "shelf-move-every-demo"),
    _tasks("shelf: start tilts spread 12° (seeds 0-1)", False, "shelf", "shelf-tilt-jitter-12", seeds=(0, 1)),
    _tasks("shelf: start tilts spread 9° (seed 0)", False, "shelf", "shelf-tilt-jitter-9", seeds=(0,)),
    _tasks("shelf: two runs a seed", False, "shelf-rerun", "shelf-members-2"),
    _tasks(
        "shelf: the crate moved between every two demos (6 seeds)", True, "shelf-rerun-6", "shelf-move-every-demo-6"
    ),
)


def run(measure: Measure, page: str) -> dict[str, Any]:
    """compare's verdict on one measure, or the reason it refused the pair."""
    config = CompareConfig(
        RESULTS / page / measure.a,
        RESULTS / page / measure.b,
        poses=measure.selection.poses,
        conditions=measure.selection.conditions,
        seeds=measure.seeds,
    )
    got: dict[str, Any] = {"a": measure.a, "b": measure.b, "selection": measure.selection.label}
    got["seeds"] = list(measure.seeds) if measure.seeds is not None else "all"
    try:
        o = compare(config).overall
    except LabError as err:
        return {**got, "verdict": f"not comparable: {err}"}
    got["counts"] = f"{o.a.successes}/{o.a.trials} against {o.b.successes}/{o.b.trials}"
    got.update(verdict=o.verdict, difference=o.difference, low=o.low, high=o.high, sentence=o.sentence)
    return got


def reading(decision: Decision, deciding: dict[str, Any]) -> str:
    """supported, within noise, contradicted or not comparable (the module's docstring)."""
    verdict = deciding["verdict"]
    if verdict == NO_DIFFERENCE:
        return "within noise"
    if verdict not in (A_BETTER, B_BETTER):
        return "not comparable"
    return "supported" if (verdict == B_BETTER) == decision.adopted else "contradicted"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--page", choices=("varied", "tasks"), help="one page's decisions (default: both)")
    parser.add_argument("--json", action="store_true", help="print the verdicts as one JSON list")
    args = parser.parse_args()
    out = []
    for d in DECISIONS:
        if args.page in (None, d.page):
            measures = [run(m, d.page) for m in d.measures]
            out.append({"page": d.page, "lever": d.lever, "adopted": d.adopted, "reading": reading(d, measures[0])})
            out[-1]["measures"] = measures
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for d in out:
        print(f"[{d['page']}] {d['lever']}: {'adopted' if d['adopted'] else 'not adopted'}; {d['reading']}")
        for m in d["measures"]:
            seeds = "" if m["seeds"] == "all" else f", seeds {','.join(map(str, m['seeds']))}"
            head = f"    {m['selection']}{seeds}: A {m['a']}, B {m['b']}"
            if "counts" not in m:
                print(f"{head}: {m['verdict']}")
                continue
            span = f"{100 * m['difference']:+.1f} points ({100 * m['low']:+.1f} to {100 * m['high']:+.1f})"
            print(f"{head}: {m['counts']}, B - A {span}: {m['verdict']}")
    tally = {r: sum(d["reading"] == r for d in out) for r in ("supported", "within noise", "contradicted")}
    tally["not comparable"] = sum(d["reading"] == "not comparable" for d in out)
    print(f"{len(out)} decisions: " + ", ".join(f"{n} {r}" for r, n in tally.items()))


if __name__ == "__main__":
    main()
