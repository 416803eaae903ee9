"""One env episode: one deploy trial (`lab._sim_trial`: `open_trial`, `judge_trial`, `trial_plan`) stepped by
the env, its action handed to the trial's loop through deploy's own policy source, its session recorded by the
recorder's `SessionRun` where the env records episodes. So an episode and a deploy trial run the same ticks on
the same start, and are judged by the same goal test, by construction.
"""

from __future__ import annotations

from contextlib import ExitStack
from typing import Any

import numpy as np

from demotape.recorder import DEFAULT_JPEG_QUALITY, DroppedTicks, LoopRun, LoopStats, SessionRun
from demotape.robot import Observation, PolicySource, StartPose, Task

from .._judge import StageJudge
from .._sim_trial import TrialResult, judge_trial, open_trial, trial_plan
from ..conditions import Condition
from .config import GymConfig


class _Given:
    """The env's action as the trial's policy (a `robot.PolicyFn`): `step` sets it, the loop's `PolicySource`
    takes it on the tick, as it takes a network's output in `deploy` (the gripper clipped to [0, 1] there)."""

    def __init__(self) -> None:
        self.action: np.ndarray | None = None

    def __call__(self, image: np.ndarray) -> np.ndarray:
        action, self.action = self.action, None
        assert action is not None, "a tick ran without an action"
        return action


class Episode:
    """One trial of `config` (its `seed` the episode's), open from construction to `close`: `first` is its
    first observation, each `step` runs one tick of the trial's loop with the action given.

    Args:
        config: the env's settings, with the episode's seed.
        task: the task.
        pose, trial, condition: which of deploy's trials the episode is (`lab._trials.trial_order`).
        keys: the env's own `demotape.session` keys of a recorded episode.
    """

    def __init__(
        self,
        config: GymConfig,
        task: Task,
        pose: StartPose,
        trial: int,
        condition: Condition | None,
        keys: dict[str, str],
    ) -> None:
        self._stack = ExitStack()
        self.result: TrialResult | None = None
        self.session: SessionRun | None = None
        try:
            opened = self._stack.enter_context(open_trial(config, task, pose, trial, condition))
            self._given = _Given()
            policy = PolicySource(self._given)
            judged = judge_trial(opened, policy, policy, config.stall_s)
            self._report = judged.report
            if config.record_to is None:
                sink = DroppedTicks(DEFAULT_JPEG_QUALITY)  # deploy's session quality: the frames a policy sees
                self.loop = LoopRun(opened.sim, judged.source, opened.workspace, sink, opened.loop, until=judged.until)
            else:
                plan = trial_plan(opened, config.record_to, config.seed, keys)
                self.session = plan.open(opened.sim, judged.source, opened.workspace, opened.loop, until=judged.until)
                self.loop = self._stack.enter_context(self.session).loop
            self.first = self.loop.capture()
        except BaseException:
            self._stack.close()
            raise

    def step(self, action: np.ndarray) -> tuple[Observation, bool]:
        """Runs one tick with `action` (checked already); the next tick's observation and whether the
        episode is over (`result` holds its outcome then)."""
        self._given.action = action
        if self.loop.tick():
            self._finish(self.loop.stats())
        return self.loop.capture(), self.result is not None

    @property
    def judge(self) -> Any:
        """The trial's judge (`TrialJudge` or `StageJudge`)."""
        return self._report.judge

    def stage(self) -> str | None:
        """A staged task's current stage (None when done, and for a task without stages)."""
        judge = self.judge
        return judge.stopped_at if isinstance(judge, StageJudge) else None

    def close(self) -> None:
        """Ends the episode; one given up on mid-way is finished as interrupted (its session still complete,
        its outcome so far in its summary)."""
        if self.result is None:
            self._finish(self.loop.stats(interrupted=True))
        self._stack.close()

    def _finish(self, stats: LoopStats) -> None:
        session = self.session
        path = None if session is None else session.finish(stats, self._report.summary).path
        self.result = self._report.result(stats, path)
