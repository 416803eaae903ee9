"""A lever study's decision rule, written before the study runs (`experiment --rule FILE`) and applied by
`compare` (docs/lab.md, "Comparing two recipes"): which trials decide and what verdict adopts the lever.

A rule file is TOML:

    # Adopt the lever where it is better than the baseline from the default poses at 16 minutes.
    adopt_if = "better"     # "better": compare says B is better; "no worse": compare does not say A is better
    minutes = 16            # the shard that decides (or shard = "cup-16"; neither: every shard both have)
    poses = "default"       # the pose set that decides (none: every one both have)
    conditions = "none"     # "none": the trials without conditions; a set's name; none given: every one
    confidence = 0.95       # the level of compare's interval

The study stores the file's text, its sha256 and the time it first took it in `rule.json` before its first stage
runs, and refuses a rerun under a changed rule: a reader of results.json can see the rule came before the result.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from demotape._io import write_text_atomic

from ._compare_read import read_source
from .compare import A_BETTER, B_BETTER, compare
from .config import CompareConfig
from .errors import LabError
from .stats import CONFIDENCE

RULE_JSON = "rule.json"
ADOPT_IF = ("better", "no worse")
_FIELDS = ("adopt_if", "shard", "minutes", "poses", "conditions", "confidence")


@dataclass(frozen=True)
class DecisionRule:
    """What decides a lever (module docstring); `text` is the rule file as written, `sha256` its digest."""

    adopt_if: str
    shard: str | None = None
    minutes: float | None = None
    poses: str | None = None
    conditions: str | None = None
    confidence: float = CONFIDENCE
    text: str = ""
    sha256: str = ""

    def __post_init__(self) -> None:
        if self.adopt_if not in ADOPT_IF:
            raise LabError(f"rule adopt_if must be one of {', '.join(map(repr, ADOPT_IF))}, not {self.adopt_if!r}")
        if self.shard is not None and self.minutes is not None:
            raise LabError("a rule names shard or minutes, not both")

    def compare_config(self, a: Path, b: Path, **changes: Any) -> CompareConfig:
        """The comparison this rule is applied to: A the baseline, B the lever, the rule's selection."""
        chosen = {k: getattr(self, k) for k in ("shard", "minutes", "poses", "conditions", "confidence")}
        return CompareConfig(a, b, **chosen, **changes)

    def words(self) -> str:
        """The rule in one line: 'adopt if B is better (default poses, 16 min)'."""
        verdict = "B is better" if self.adopt_if == "better" else "A is not better"
        where = [f"{self.minutes:g} min" if self.minutes is not None else self.shard or "every shard"]
        where += [f"{self.poses} poses" if self.poses else "every pose set"]
        if self.conditions:
            where.append("no conditions" if self.conditions == "none" else f"conditions {self.conditions}")
        return f"adopt if {verdict} ({', '.join(where)}, {self.confidence:.0%} interval)"

    def adopts(self, verdict: str) -> bool:
        """Whether compare's verdict (B the lever) adopts the lever under this rule."""
        return verdict == B_BETTER if self.adopt_if == "better" else verdict != A_BETTER

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_rule(path: Path) -> DecisionRule:
    """The rule in `path` (module docstring).

    Raises:
        LabError: a file that does not exist or read, an unknown key, or a bad value, named.
    """
    try:
        text = path.read_text()
        data = tomllib.loads(text)
    except FileNotFoundError:
        raise LabError(f"no rule file {path}") from None
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise LabError(f"rule {path}: {err}") from None
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise LabError(f"rule {path}: unknown key {unknown[0]!r}; a rule has {', '.join(_FIELDS)}")
    if "adopt_if" not in data:
        raise LabError(f"rule {path}: adopt_if is missing ({' or '.join(map(repr, ADOPT_IF))})")
    if "minutes" in data:
        data["minutes"] = float(data["minutes"])
    sha = hashlib.sha256(text.encode()).hexdigest()
    return DecisionRule(**data, text=text, sha256=sha)


def store_rule(out_dir: Path, rule: DecisionRule) -> dict[str, Any]:
    """The rule as the study keeps it (out_dir/rule.json: the rule, `stored_at` the UTC time it was first
    stored); written the first time, checked every time after.

    Raises:
        LabError: the study already holds another rule (a rule changed after the study began).
    """
    file = out_dir / RULE_JSON
    if file.exists():
        kept = dict(json.loads(file.read_text()))
        if kept["sha256"] != rule.sha256:
            raise LabError(
                f"study {out_dir} was started under another rule (stored {kept['stored_at']}, sha256 "
                f"{kept['sha256'][:12]}); a rule changed after a study began is refused: start a new study"
            )
        return kept
    kept = {**rule.to_dict(), "stored_at": datetime.now(UTC).isoformat(timespec="seconds")}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(file, json.dumps(kept, indent=2) + "\n")
    return kept


def stored_rule(kept: dict[str, Any]) -> DecisionRule:
    """A rule as results.json or rule.json hold it."""
    return DecisionRule(**{k: v for k, v in kept.items() if k in (*_FIELDS, "text", "sha256")})


@dataclass(frozen=True)
class Decision:
    """A rule applied: its words, compare's verdict on the rule's trials, and whether that adopts the lever."""

    rule: str
    verdict: str
    sentence: str
    adopt: bool

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def decide(rule: DecisionRule, baseline: Path, lever: Path) -> Decision:
    """`rule` applied to the lever study (B) against its baseline (A), on the rule's selection of trials.

    Raises:
        LabError: A and B cannot be paired on the rule's trials (compare's refusals).
    """
    measure = compare(rule.compare_config(baseline, lever)).overall
    return Decision(rule.words(), measure.verdict, measure.sentence, rule.adopts(measure.verdict))


def applied_rule(config: CompareConfig, file: Path | None) -> Decision | None:
    """The decision of the rule in `file`, or else of the rule B stored before it ran, on A and B (None:
    neither)."""
    if file is not None:
        rule = load_rule(file)
    elif (kept := read_source(config.b).rule) is not None:
        rule = stored_rule(kept)
    else:
        return None
    return decide(rule, config.a, config.b)
