"""Study presets: a trainer recipe plus how a study records and slices its demonstrations, and a task's own
`[recipe]` applied to one (importable without torch, MuJoCo or rerun, as the CLI's flags need)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from demotape.trainer.config import CHECKPOINTS, TrainConfig
from demotape.trainer.errors import TrainerError
from demotape.trainer.recipes import RECIPE_FIELDS, RECIPES, Recipe

from .errors import LabError

if TYPE_CHECKING:
    from demotape.robot.task.load import Task


STUDY_FIELDS = ("fps", "perturb", "checkpoint", "members")  # a Preset's own fields, beside its recipe's
CHUNK_FIELDS = ("chunk_execution", "open_loop_steps", "ensemble_m")  # a chunk preset's own: how its trials act
CHUNK_DEFAULTS: dict[str, Any] = {"chunk_execution": "ensemble", "open_loop_steps": 10, "ensemble_m": 0.01}
MAX_MEMBERS = 8
MEMBER_SEED_STEP = 1000  # member k of training seed s trains with seed s + 1000 k: no study's seeds reach it


@dataclass(frozen=True)
class Preset:
    """A study preset: a trainer recipe and how the study records and slices its demonstrations.

    Attributes:
        recipe: the training settings (`demotape.trainer.recipes`).
        fps: slice rate per second of recorded time; 15.5 keeps Table I's image counts with DART demos.
        perturb: the teacher's DART push during demos (fraction of full stick; 0 = off).
        checkpoint: which weights each shard deploys: "last" (the final epoch) or "best" (lowest validation
            loss). With a few held-out demos the validation minimum is noisy and often an early, undertrained
            epoch; the final one gives every shard the same training.
        members: training runs per training seed, deployed as one policy, their mean twist (`make_ensemble`);
            member k trains with the seed + `MEMBER_SEED_STEP` * k (member 0: a single-run study's run).
        chunk_execution, open_loop_steps, ensemble_m: how a chunk policy's trials turn its chunks into actions
            (`DeployConfig`'s fields of the same names: "ensemble" with ACT's rate m, or "open-loop" with n
            steps); a chunk preset's alone (`recipe.policy == "chunk"`).
    """

    recipe: Recipe
    fps: float = 15.5
    perturb: float = 0.3
    checkpoint: str = "last"
    members: int = 1
    chunk_execution: str = CHUNK_DEFAULTS["chunk_execution"]
    open_loop_steps: int = CHUNK_DEFAULTS["open_loop_steps"]
    ensemble_m: float = CHUNK_DEFAULTS["ensemble_m"]

    def __post_init__(self) -> None:
        if self.checkpoint not in CHECKPOINTS:
            raise LabError(f"Preset.checkpoint must be 'last' or 'best', got {self.checkpoint!r}")
        if not 1 <= self.members <= MAX_MEMBERS:
            raise LabError(f"Preset.members must be 1 to {MAX_MEMBERS} training runs per seed, got {self.members}")
        if self.recipe.policy != "chunk":
            changed = [f for f in CHUNK_FIELDS if getattr(self, f) != CHUNK_DEFAULTS[f]]
            if changed:
                raise LabError(f"Preset.{changed[0]} is a chunk policy's setting: use --preset chunk")
        elif self.members > 1:
            raise LabError("Preset.members: an ensemble of chunk policies is not supported yet; members must be 1")
        if self.chunk_execution not in ("ensemble", "open-loop"):
            raise LabError(f"Preset.chunk_execution must be 'ensemble' or 'open-loop', got {self.chunk_execution!r}")

    def with_changes(self, changes: dict[str, Any]) -> Preset:
        """This preset with some fields changed, recipe fields and study fields named alike (flat)."""
        unknown = set(changes) - set(RECIPE_FIELDS) - set(STUDY_FIELDS) - set(CHUNK_FIELDS)
        if unknown:
            raise LabError(f"unknown preset field(s) {', '.join(sorted(unknown))}")
        recipe = replace(self.recipe, **{k: v for k, v in changes.items() if k in RECIPE_FIELDS})
        return replace(self, recipe=recipe, **{k: v for k, v in changes.items() if k not in RECIPE_FIELDS})

    def to_dict(self) -> dict[str, Any]:
        """Plain values, flat: the recipe's fields beside the study's (results.json's `settings`)."""
        own = STUDY_FIELDS + (CHUNK_FIELDS if self.recipe.policy == "chunk" else ())
        return {**self.recipe.to_dict(), **{name: getattr(self, name) for name in own}}

    def deploy_fields(self) -> dict[str, Any]:
        """The `DeployConfig` fields of this preset's trials: a chunk policy's execution and its one setting
        (a regressor's: none, so its trials are what they were)."""
        if self.recipe.policy != "chunk":
            return {}
        setting = "open_loop_steps" if self.chunk_execution == "open-loop" else "ensemble_m"
        return {"chunk_execution": self.chunk_execution, setting: getattr(self, setting)}

    def weights(self, run: Path) -> Path:
        """The checkpoint of a run directory this preset deploys."""
        return run / CHECKPOINTS[self.checkpoint]

    def train_config(self, shard: Path, out_dir: Path, **changes: Any) -> TrainConfig:
        """The TrainConfig of this preset's recipe (see `Recipe.train_config`)."""
        return self.recipe.train_config(shard, out_dir, **changes)


PRESETS = {
    # The fast recipe on DART demos (a 2-core CPU in about 13 minutes per seed plus 2 for the recording).
    "fast": Preset(RECIPES["fast"]),
    # As the paper: its recipe (224 px, the full ResNet-18, 30 epochs; a GPU), no DART push.
    "paper": Preset(RECIPES["paper"], fps=16.6, perturb=0.0),
    # The chunk policy (every camera, the state and the wrench; 20 future actions) at the fast recipe's size,
    # its trials under ACT's temporal ensembling (docs/trainer.md, "The chunk policy").
    "chunk": Preset(RECIPES["chunk"]),
}


def parse_overrides(text: str) -> dict[str, Any]:
    """`augment=true,epochs=30` -> {"augment": True, "epochs": 30}: preset fields (a recipe's or the study's,
    `Preset.with_changes`), each value read as its field's type (true/false for a switch).

    Raises:
        LabError: not FIELD=VALUE pairs, an unknown field, or a value its field's type does not read.
    """
    example = {**PRESETS["fast"].to_dict(), **PRESETS["chunk"].to_dict()}
    out: dict[str, Any] = {}
    for part in (p.strip() for p in text.split(",")):
        name, sep, raw = part.partition("=")
        name, raw = name.strip(), raw.strip()
        if not sep or not name or not raw:
            raise LabError(f"expected FIELD=VALUE pairs like augment=true,epochs=30, got {text!r}")
        if name not in example:
            raise LabError(f"unknown preset field {name!r}; the fields are {', '.join(example)}")
        kind = type(example[name])
        if kind is bool:
            if raw.lower() not in ("true", "false"):
                raise LabError(f"{name} is a switch: true or false, got {raw!r}")
            out[name] = raw.lower() == "true"
            continue
        try:
            out[name] = kind(raw)
        except ValueError:
            raise LabError(f"{name} takes a number ({kind.__name__}), got {raw!r}") from None
    return out


_KIND_RULES = {bool: "true or false", int: "a whole number", float: "a number", str: "a string"}
_TASK_RECIPES: dict[tuple[str, int], dict[str, Any]] = {}  # (task ref, file mtime) -> its checked recipe


def recipe_errors(task: Task) -> list[str]:
    """One line per bad value of a task's `[recipe]` (docs/tasks.md, "Recipe"), each naming the spec, the key
    and what is valid: every key must be a study preset field (`Preset.with_changes`) and its value one that
    field takes."""
    fields_ = PRESETS["fast"].to_dict()
    lines = []
    typed: dict[str, Any] = {}
    for key, value in (task.recipe or {}).items():
        if key not in fields_:
            lines.append(f"{task.source}: unknown key recipe.{key}; valid keys: {', '.join(sorted(fields_))}")
            continue
        kind = type(fields_[key])
        if type(value) is kind or (kind is float and type(value) is int):
            typed[key] = kind(value)
        else:
            lines.append(f"{task.source}: recipe.{key} = {value!r}: must be {_KIND_RULES[kind]}")
    together = _recipe_error(typed)
    if together:  # a value that needs another key (down_linear, down_input) is good beside it
        alone = {key: _recipe_error({key: value}) for key, value in typed.items()}
        lines += [f"{task.source}: recipe.{k} = {typed[k]!r}: {err}" for k, err in alone.items() if err]
        if not any(alone.values()):
            lines.append(f"{task.source}: recipe: {together}")
    return lines


def _recipe_error(changes: dict[str, Any]) -> str | None:
    """Why the fast preset with `changes` trains nothing, or None."""
    try:
        PRESETS["fast"].with_changes(changes).train_config(Path("."), Path("."))
    except (LabError, TrainerError) as err:
        return str(err)
    return None


def task_recipe(task: Task | str) -> dict[str, Any]:
    """A task's `[recipe]`, checked (empty: the task has none); `task` is a Task or a built-in name or spec file.

    Raises:
        TaskError: the task cannot be read, or its recipe has bad values (one line each).
    """
    from demotape.robot.task.load import TaskError, load_task

    if isinstance(task, str):
        path = Path(task)
        key = (task, path.stat().st_mtime_ns if path.is_file() else 0)  # a spec file edited is read again
        if key not in _TASK_RECIPES:
            _TASK_RECIPES[key] = task_recipe(load_task(task))
        return dict(_TASK_RECIPES[key])
    lines = recipe_errors(task)
    if lines:
        raise TaskError(lines)
    return dict(task.recipe or {})


def task_preset(name: str, task: Task | str, overrides: dict[str, Any] | None = None) -> Preset:
    """The preset `name` as `task` is taught: the task's `[recipe]` applied to it, then `overrides` (a study's
    `--set`: they win over the task's recipe)."""
    return PRESETS[name].with_changes({**task_recipe(task), **(overrides or {})})
