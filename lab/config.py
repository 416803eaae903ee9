"""The lab's settings, importable without torch, MuJoCo or rerun (the CLI derives `deploy`'s, `experiment`'s
and `quickstart`'s flags from them): a deployment, a study (its presets in presets.py), the quickstart."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

from demotape.robot.config import BACKENDS, as_stored, check_camera_size
from demotape.trainer.chunking import ACT_M
from demotape.trainer.errors import TrainerError

from .errors import LabError
from .executor.jobs import ExecutorConfig
from .presets import PRESETS, Preset, task_preset
from .stats import CONFIDENCE

if TYPE_CHECKING:
    pass

STAGES = "stages.json"  # a study's wall time per stage


TAKEOVERS = (None, "teacher", "gamepad", "spacemouse")
ChunkExecution = Literal["ensemble", "open-loop"]  # trainer/chunking.py: TemporalEnsemble, OpenLoop
CHUNK_EXECUTIONS: tuple[str, ...] = get_args(ChunkExecution)
OPEN_LOOP_STEPS = 10  # of a chunk's actions before the next is asked for: a third of a second at 30 Hz
CHUNK_FIELDS = ("chunk_execution", "open_loop_steps", "ensemble_m")


def _check_stall(owner: str, stall_s: float | None) -> None:
    """The stall rule's window (lab/stall.py), where `DeployConfig` and `ExperimentConfig` take it."""
    if stall_s is not None and not (stall_s >= 0.1 and math.isfinite(stall_s)):
        raise LabError(f"{owner}.stall_s must be >= 0.1 s or None (no stall rule), got {stall_s}")


@dataclass(frozen=True)
class DeployConfig:
    """Settings of `demotape deploy`.

    Attributes:
        policy: RUN_DIR/model.pt.
        out_dir: where the trial sessions and report.json go.
        trials: trials per start pose.
        poses: start-pose file or one of the task's named sets ("default", "holdout"; None: "default").
        seed: seeds the trial-level start noise (so a pose's trials differ).
        timeout_s: session-clock time a trial may take [s] (None: the task's goal.time_limit_s).
        stall_s: a sim trial whose camera has moved under 2 mm and turned under 1 degree for this long [s],
            away from the goal, ends there as a failure (a static scene and a policy of the image hold it
            there; lab/stall.py); None runs every trial to its goal or timeout. Off while someone may take
            over.
        camera_size: rendered image size [px] (the policy resizes as in training).
        runtime: policy runtime: "auto" (ONNX Runtime where installed, else torch), "onnxruntime" or "torch".
        target_xy: the task target's fixed position [m] (None: where the task's scene puts it).
        workspace: safety workspace TOML file; None is the task's own (the cup scene's default unless the
            task has a [safety] table).
        max_image_age_s: a tick whose camera frame is older than this commands zero twist (a frozen or
            stalled camera must stop the arm, not let it act on an old view) [s].
        force: overwrite an earlier report in out_dir.
        workers: trials run in this many processes at once, each with an equal share of the cores for
            inference (1: in this process). Trials are seeded per (seed, pose, trial): any count gives the
            same trials.
        takeover: who may take over from the policy (HG-DAgger): None, "teacher" (the scripted teacher by
            its documented rule, robot/takeover.py), "gamepad" or "spacemouse" (a person holding the takeover
            button). The corrections are recorded as demonstrations.
        takeover_device: which device (a part of its name; "" for the first).
        takeover_map: the device's mapping TOML (None: the shipped default).
        realtime: pace trials to the wall clock (on by default when a person takes over).
        robot: the backend, "sim" or "ur". On a real arm ("ur") one trial runs from wherever the arm is,
            until the timeout or Ctrl-C; success is the operator's judgement, where asked (lab/_robot_trial.py).
        robot_config: the robot TOML ("ur" only).
        camera: replaces the robot TOML's camera source ("ur" only).
        task: the task whose scene, goal and poses the trials use: a built-in name or a task TOML (None: the
            task the policy was trained on).
        force_task: run a policy in a task other than the one it was trained on (refused otherwise).
        conditions: run the pose set once under each condition (a fixed scene change: lights, table, target
            colour, distractors, camera) and report success per condition: a set of the task's built-in
            condition file ("default", "holdout"), one condition of it by name, or a condition TOML file (its
            default set); None: the task's own scene (docs/lab.md, "Conditions").
        chunk_execution: how a chunk policy's chunks become one action per tick: "ensemble" (ACT's temporal
            ensembling: the policy every tick, each tick's action the weighted mean of every chunk covering it)
            or "open-loop" (a chunk's first open_loop_steps actions, then the next chunk); None: "ensemble".
            Refused, like the two below, for a regressor policy (it gives one action per tick).
        open_loop_steps: the actions of a chunk executed open-loop before the policy is asked again (None: 10).
        ensemble_m: ACT's ensembling rate m, weights exp(-m i) with i = 0 the oldest chunk's (None: 0.01).
    """

    policy: Path
    out_dir: Path
    trials: int = 2
    poses: Path | str | None = None
    seed: int = 0
    timeout_s: float | None = None
    stall_s: float | None = 5.0
    camera_size: int = 224
    runtime: str = "auto"
    target_xy: tuple[float, float] | None = None
    workspace: Path | None = None
    max_image_age_s: float = 0.2
    force: bool = False
    workers: int = 1
    takeover: str | None = None
    takeover_device: str = ""
    takeover_map: Path | None = None
    realtime: bool | None = None
    robot: str = "sim"
    robot_config: Path | None = None
    camera: str | None = None
    task: str | None = None
    force_task: bool = False
    conditions: str | None = None
    chunk_execution: ChunkExecution | None = None
    open_loop_steps: int | None = None
    ensemble_m: float | None = None

    def __post_init__(self) -> None:
        self._check_chunk()
        if self.trials < 1:
            raise LabError(f"DeployConfig.trials must be >= 1, got {self.trials}")
        if self.timeout_s is not None and not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise LabError(f"DeployConfig.timeout_s must be > 0, got {self.timeout_s}")
        _check_stall("DeployConfig", self.stall_s)
        check_camera_size("DeployConfig.camera_size", self.camera_size, LabError)
        if not self.max_image_age_s > 0:
            raise LabError(f"DeployConfig.max_image_age_s must be > 0, got {self.max_image_age_s}")
        if self.workers < 1:
            raise LabError(f"DeployConfig.workers must be >= 1, got {self.workers}")
        if self.takeover not in TAKEOVERS:
            raise LabError(f"DeployConfig.takeover must be one of {TAKEOVERS[1:]} or None, got {self.takeover!r}")
        if self.takeover in ("gamepad", "spacemouse") and self.workers > 1:
            raise LabError("DeployConfig: a person taking over needs workers = 1 (one trial at a time)")
        if self.robot not in BACKENDS:
            raise LabError(f"DeployConfig.robot must be one of {', '.join(BACKENDS)}, got {self.robot!r}")
        if self.robot != "sim" and self.takeover is not None:
            raise LabError("DeployConfig.takeover runs in the sim only: a real-arm trial runs the policy alone")
        if self.robot != "sim" and self.conditions is not None:
            raise LabError("DeployConfig.conditions are sim scenes: a real arm runs in the room it is in")

    def _check_chunk(self) -> None:
        if self.chunk_execution not in (None, *CHUNK_EXECUTIONS):
            raise LabError(
                f"DeployConfig.chunk_execution must be one of {', '.join(CHUNK_EXECUTIONS)} or None, "
                f"got {self.chunk_execution!r}"
            )
        if self.open_loop_steps is not None and (isinstance(self.open_loop_steps, bool) or self.open_loop_steps < 1):
            raise LabError(f"DeployConfig.open_loop_steps must be >= 1, got {self.open_loop_steps}")
        if self.ensemble_m is not None and not math.isfinite(self.ensemble_m):
            raise LabError(f"DeployConfig.ensemble_m must be a finite number, got {self.ensemble_m}")
        execution = self.chunk_execution or CHUNK_EXECUTIONS[0]
        if self.open_loop_steps is not None and execution != "open-loop":
            raise LabError(f"DeployConfig.open_loop_steps is open-loop execution's: chunk_execution is {execution!r}")
        if self.ensemble_m is not None and execution != "ensemble":
            raise LabError(f"DeployConfig.ensemble_m is temporal ensembling's: chunk_execution is {execution!r}")

    @property
    def chunk_given(self) -> bool:
        """Whether any chunk execution field is set (a regressor's deployment refuses them)."""
        return any(getattr(self, name) is not None for name in CHUNK_FIELDS)

    def chunk_settings(self) -> dict[str, Any]:
        """How a chunk policy runs, defaults filled in: {"execution": "ensemble", "m": M} or {"execution":
        "open-loop", "steps": N} (a chunk policy's session metadata and report hold it)."""
        if (self.chunk_execution or CHUNK_EXECUTIONS[0]) == "open-loop":
            return {"execution": "open-loop", "steps": self.open_loop_steps or OPEN_LOOP_STEPS}
        return {"execution": "ensemble", "m": ACT_M if self.ensemble_m is None else self.ensemble_m}

    @property
    def paced(self) -> bool:
        """Whether trials run in real time."""
        return self.realtime if self.realtime is not None else self.takeover in ("gamepad", "spacemouse")

    def to_dict(self) -> dict[str, Any]:
        """Plain values."""
        d = as_stored(asdict(self))
        for key in ("policy", "out_dir", "poses", "workspace", "takeover_map", "robot_config"):
            d[key] = None if d[key] is None else str(d[key])
        for key in ("conditions", *CHUNK_FIELDS):
            if d[key] is None:  # left out: a deployment without them records what it did before them
                del d[key]
        return d


@dataclass(frozen=True)
class ExperimentConfig:
    """Settings of `demotape experiment`.

    Attributes:
        out_dir: the study directory (recordings/, shards/, runs/, deploy/, results.*, stages.json).
        preset: "fast", "paper" or "chunk" (the chunk policy, docs/trainer.md).
        minutes: the shards' demo minutes.
        task: the task taught and tested: a built-in name (`demotape tasks`) or a task TOML (docs/tasks.md).
        poses: deployment start poses: a pose file, or one of the task's named sets (None is "default").
        trials: trials per pose.
        timeout_s: session seconds per trial (None: the task's goal.time_limit_s).
        stall_s: a trial at rest away from the goal this long ends as a failure (DeployConfig.stall_s; None:
            every trial runs to its goal or timeout).
        seed: seeds the teacher, the split, training (seed, seed + 1, ... for `seeds` runs) and trial noise.
        seeds: training runs per shard, each with its own seed: the spread of the success rate over them is
            the error bar a single run cannot give.
        holdout_poses: a second pose set the shards in `holdout_minutes` are also deployed from (None: none).
        holdout_minutes: which shards are deployed from `holdout_poses` too.
        conditions: condition sets the shards in `holdout_minutes` are also deployed under, from `poses`, each
            condition with the whole pose set ("default" or "holdout" of the task's built-in condition file, one
            condition of it by name, or a condition TOML file: its default set; docs/lab.md, "Conditions");
            results.md has a table per set (empty: none).
        overrides: preset fields to change, a recipe's or the study's (`Preset.with_changes`; on the
            command line `--set augment=true,epochs=30`): how a study measures one lever against its preset.
            They apply over the task's own `[recipe]` (docs/tasks.md, "Recipe"), and win where both set a field.
        dagger: HG-DAgger rounds after each shard's first training (0: none; player/_dagger.py).
        dagger_trials: collection trials per round (one per start pose drawn like the demos').
        dagger_minutes: the shards DAgger starts from (empty: all).
        correction_weight: how many times a correction row counts in DAgger retraining (TrainConfig).
        baseline: the study this one's lever is measured against (A; this study is B): results.md and
            results.json get `compare`'s verdict of the two, on every trial both ran (None: none).
        rule: a decision rule file (lab/rule.py: which trials decide, what verdict adopts the lever), stored in
            the study before its first stage and applied against `baseline` (None: none).
        executor: where the stages run (this process, local processes, or Ray) and what each asks for.
    """

    out_dir: Path
    preset: str = "fast"
    minutes: tuple[float, ...] = (4.0, 8.0, 12.0, 16.0, 20.0)
    task: str = "cup"
    poses: Path | str | None = None
    trials: int = 2
    timeout_s: float | None = None
    stall_s: float | None = 5.0
    seed: int = 0
    seeds: int = 1
    holdout_poses: Path | str | None = "holdout"
    holdout_minutes: tuple[float, ...] = (16.0, 20.0)
    conditions: tuple[str, ...] = ()
    overrides: dict[str, Any] = field(default_factory=dict)
    dagger: int = 0
    dagger_trials: int = 18
    dagger_minutes: tuple[float, ...] = ()
    correction_weight: float = 1.0
    baseline: Path | None = None
    rule: Path | None = None
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)

    def __post_init__(self) -> None:
        if self.baseline is not None and Path(self.baseline).resolve() == Path(self.out_dir).resolve():
            raise LabError(f"ExperimentConfig.baseline {self.baseline} is the study itself: name another study")
        if self.preset not in PRESETS:
            raise LabError(f"unknown preset {self.preset!r}; choose from {', '.join(PRESETS)}")
        if self.seeds < 1:
            raise LabError(f"ExperimentConfig.seeds must be >= 1, got {self.seeds}")
        _check_stall("ExperimentConfig", self.stall_s)
        if self.dagger < 0 or self.dagger_trials < 1:
            raise LabError("ExperimentConfig.dagger must be >= 0 and dagger_trials >= 1")
        if any(m not in self.minutes for m in self.dagger_minutes):
            raise LabError(f"ExperimentConfig.dagger_minutes {self.dagger_minutes} must be among {self.minutes}")
        if isinstance(self.conditions, str):
            raise LabError(f"ExperimentConfig.conditions must be a tuple of sets or files, got {self.conditions!r}")
        try:  # an unknown preset field or a bad value in `overrides` is refused here, before anything runs
            settings = self.settings()
            settings.train_config(self.out_dir, self.out_dir)
        except TrainerError as err:
            raise LabError(f"ExperimentConfig.overrides {self.overrides}: {err}") from None
        if settings.members > 1 and self.dagger:  # `members` runs per seed: an ensemble
            raise LabError(f"ExperimentConfig.dagger: a DAgger round warm-starts one run, not {settings.members}")
        names = [condition_set_name(ref) for ref in self.conditions]
        if len(set(names)) < len(names) or not all(names):
            raise LabError(
                f"ExperimentConfig.conditions {list(self.conditions)}: each set needs its own name (a set name, "
                f"or a file whose name differs from the others'), got {names}"
            )

    def settings(self) -> Preset:
        """The preset as the task is taught (its `[recipe]`), with any overrides applied over that."""
        return task_preset(self.preset, self.task, self.overrides)

    def train_seeds(self) -> list[int]:
        """The training seeds: seed, seed + 1, ..."""
        return [self.seed + k for k in range(self.seeds)]


def condition_set_name(ref: str) -> str:
    """A condition set's name in a study's results and folders: the set or condition name itself, or a
    condition file's name without `.toml` (`lab/cup-lab.toml` -> "cup-lab")."""
    return Path(ref).stem if ref.endswith(".toml") or "/" in ref else ref


DETECT = 0.05
"""The difference in success `compare` sizes "N more trials" for when A and B came out level: 5 points, about
one trial in 18 of the paper's protocol."""


@dataclass(frozen=True)
class CompareConfig:
    """Settings of `demotape compare` (docs/lab.md, "Comparing two recipes").

    Attributes:
        a: the first deploy run or study (its directory, report.json or results.json).
        b: the second, of the same task, on the same trials.
        shard: compare this shard alone (None: every shard both have, pooled, and each apart).
        minutes: compare the shard of this many demo minutes alone.
        poses: compare this pose set alone ("default", "holdout"; None: every one both have).
        conditions: compare this condition set alone ("none": the trials without conditions; None: all).
        seeds: compare these training seeds alone, each of which both sides must have (None: every seed; a
            screen stopped after seed 0 against a 3-seed study: (0,)).
        confidence: the level of the difference's interval.
        detect: the difference in success to size "N more trials" for when A and B came out level.
        seed: seeds the bootstrap (the same seed, the same output).
        reps: bootstrap replicates.
        other_task: compare runs of two tasks whose trials are the same (a task and its varied version, from
            one pose set under one condition set: the clean cup's policy against cup-varied's), their shards
            paired by demo minutes; every other key must still match.
    """

    a: Path
    b: Path
    shard: str | None = None
    minutes: float | None = None
    poses: str | None = None
    conditions: str | None = None
    seeds: tuple[int, ...] | None = None
    confidence: float = CONFIDENCE
    detect: float = DETECT
    seed: int = 0
    reps: int = 4000
    other_task: bool = False

    def __post_init__(self) -> None:
        if not 0.5 <= self.confidence < 1:
            raise LabError(f"CompareConfig.confidence must be in [0.5, 1), got {self.confidence}")
        if not 0 < self.detect <= 1:
            raise LabError(f"CompareConfig.detect must be in (0, 1], got {self.detect}")
        if self.reps < 100:
            raise LabError(f"CompareConfig.reps must be >= 100, got {self.reps}")
        if self.shard is not None and self.minutes is not None:
            raise LabError("CompareConfig: give shard or minutes, not both")
        if self.seeds is not None and (not self.seeds or len(set(self.seeds)) < len(self.seeds)):
            raise LabError(f"CompareConfig.seeds must name one or more distinct seeds, got {self.seeds}")


@dataclass(frozen=True)
class QuickstartConfig:
    """Settings of `demotape quickstart` (the defaults take about 3 minutes on a 2-core CPU).

    The recipe is the fast study preset's (DART demos, 96 px through a half-width ResNet-18 with layer4
    dilated, bf16, quarter-turn augmentation) on 6 minutes of demonstrations: 3 start poses then reach the
    goal where the same recipe on 3 minutes and a plain 96 px ResNet-18 did not.

    Attributes:
        out_dir: where everything goes.
        minutes: demonstration minutes to record (all of them make the one shard).
        image_size: training and policy input size [px].
        epochs: training epochs.
        timeout_s: session seconds per deployment trial.
        seed: seeds the teacher, the split and training.
        force: replace an earlier quickstart in out_dir.
        task: the task: a built-in name (`demotape tasks`) or a task TOML (docs/tasks.md).
    """

    out_dir: Path
    minutes: float = 6.0
    image_size: int = 96
    epochs: int = 20
    timeout_s: float = 30.0
    seed: int = 0
    force: bool = False
    task: str = "cup"


@dataclass(frozen=True)
class LearnConfig:
    """Settings of the learner behind `record --learn`, `teleop --learn` and `advise` (docs/lab.md, "Learning
    while recording").

    Attributes:
        out_dir: the learner's directory: shards/ (one nested shard per checkpoint), runs/ (a normal run
            directory per checkpoint), estimates/ (each checkpoint's closed-loop trials) and learn.json.
        every_minutes: a checkpoint every this many demo minutes.
        until_minutes: `advise` stops after the checkpoint at this many demo minutes (None: the recordings' end).
        epochs: training epochs per checkpoint, each continuing the previous checkpoint's weights (a warm
            start; the first from scratch), with the preset's recipe otherwise.
        preset: the study preset whose recipe, slice rate and deployed checkpoint the learner uses.
        seed: seeds the split, every training run and the estimate's trials.
        trials: closed-loop trials per start pose of each checkpoint's estimate (the sim only).
        poses: the estimate's start poses: one of the task's named sets or a pose file (None: "default").
        estimate: run the closed-loop estimate (the sim); off, the advice rests on the validation curve.
        timeout_s: session seconds per estimate trial (None: the task's goal.time_limit_s).
        workers: the estimate's trials run in this many processes (`deploy --workers`; beside a recording,
            keep 1: the session's loop needs its core).
        overrides: preset fields to change (`Preset.with_changes`, as `experiment --set`).
        threads: torch threads while the session records (None: 1); all cores once it has ended.
        success: the advisor's bar: the share of a checkpoint's trials that must succeed (AdviceRule).
        stable: good checkpoints in a row that say "enough" (AdviceRule).
        force: replace an earlier learner's directory.
    """

    out_dir: Path
    every_minutes: float = 2.0
    until_minutes: float | None = None
    epochs: int = 5
    preset: str = "fast"
    seed: int = 0
    trials: int = 2
    poses: str | None = None
    estimate: bool = True
    timeout_s: float | None = None
    workers: int = 1
    overrides: dict[str, Any] = field(default_factory=dict)
    threads: int | None = None
    success: float = 17 / 18
    stable: int = 2
    force: bool = False

    def __post_init__(self) -> None:
        if not (self.every_minutes > 0 and math.isfinite(self.every_minutes)):
            raise LabError(f"LearnConfig.every_minutes must be > 0, got {self.every_minutes}")
        if self.until_minutes is not None and not self.until_minutes > 0:
            raise LabError(f"LearnConfig.until_minutes must be > 0, got {self.until_minutes}")
        if self.epochs < 1 or self.trials < 1 or self.workers < 1:
            raise LabError(
                f"LearnConfig.epochs, trials and workers must be >= 1, got {self.epochs}, {self.trials}, {self.workers}"
            )
        if self.preset not in PRESETS:
            raise LabError(f"unknown preset {self.preset!r}; choose from {', '.join(PRESETS)}")
        if self.threads is not None and self.threads < 1:
            raise LabError(f"LearnConfig.threads must be >= 1, got {self.threads}")
        self.rule()  # validates success and stable
        self.settings()  # validates the overrides

    def settings(self) -> Preset:
        """The preset with the overrides."""
        return PRESETS[self.preset].with_changes(self.overrides)

    def rule(self) -> Any:
        """The advisor's rule (`lab.advice.AdviceRule`)."""
        from .advice import AdviceRule

        return AdviceRule(success=self.success, stable=self.stable)

    def checkpoints(self, total_minutes: float) -> list[float]:
        """The checkpoints' demo minutes for `total_minutes` of demos: every `every_minutes`, the last rounded
        up (it holds everything), none past `until_minutes`."""
        n = max(1, math.ceil(total_minutes / self.every_minutes - 1e-9))
        every = [round(self.every_minutes * k, 6) for k in range(1, n + 1)]
        if self.until_minutes is None:
            return every
        return [m for m in every if m <= self.until_minutes + 1e-9] or every[:1]

    def to_dict(self) -> dict[str, Any]:
        """Plain values."""
        d = asdict(self)
        d["out_dir"] = str(self.out_dir)
        return d
