"""The lab room: the application layer above the player. Closed-loop deployment (sim trials and a real-arm
trial, pose sets, reports), the executor (task model, process pool, Ray), the study (presets, stages, DAgger,
results), the learner and its advisor (`advise`, `record --learn`), two recipes compared (`compare`), the deploy
and study views, and the quickstart. It may import every room; nothing imports it."""

from __future__ import annotations

from typing import TYPE_CHECKING

from demotape._lazy import exports

if TYPE_CHECKING:
    from ._sim_trial import TrialResult, run_trial
    from .advice import AdviceRule, advise, enough_at
    from .compare import Comparison, compare
    from .config import CompareConfig, DeployConfig, ExperimentConfig, LearnConfig, QuickstartConfig
    from .deploy import deploy
    from .errors import LabError
    from .executor.jobs import ExecutorConfig, Failed, Job, Need
    from .executor.run import run_tasks
    from .learn import Learner, advise_sessions
    from .live_learn import LiveLearner
    from .poses import DEFAULT_POSES, HOLDOUT_POSES, load_poses
    from .presets import PRESETS, Preset
    from .quickstart import Artifact, quickstart
    from .rule import DecisionRule, load_rule
    from .study import experiment, plan
    from .view import view

__all__ = [
    "AdviceRule",
    "Artifact",
    "CompareConfig",
    "Comparison",
    "DEFAULT_POSES",
    "DecisionRule",
    "DeployConfig",
    "ExecutorConfig",
    "ExperimentConfig",
    "Failed",
    "HOLDOUT_POSES",
    "Job",
    "LabError",
    "LearnConfig",
    "Learner",
    "LiveLearner",
    "Need",
    "PRESETS",
    "Preset",
    "QuickstartConfig",
    "TrialResult",
    "advise",
    "advise_sessions",
    "compare",
    "deploy",
    "enough_at",
    "experiment",
    "load_poses",
    "load_rule",
    "plan",
    "quickstart",
    "run_tasks",
    "run_trial",
    "view",
]

__getattr__, __dir__ = exports(__name__, __file__)
