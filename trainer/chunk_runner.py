"""A chunk policy as a control loop's policy of the whole observation (`demotape.robot.ObservationPolicy`).

The loop hands `observe` each tick's `Observation`; the runner keeps what a chunk policy needs across ticks and
the loop does not: the tick count, the wrench history (each tick's `Observation.latest_wrench`, oldest first)
and the execution's chunks (`OpenLoop` or `TemporalEnsemble`). It asks the policy only on the ticks the
execution `wants`, so an open-loop run of n steps pays for inference once every n ticks.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt

from .policy_input import PolicyInput, observed_input

if TYPE_CHECKING:
    from demotape.robot import Observation

F64 = npt.NDArray[np.float64]


class ChunkActor(Protocol):
    """What the runner asks of a policy: `act` (K x A actions from this tick on) and the wrench ticks it reads
    (`ChunkPolicy.wrench_history`)."""

    @property
    def wrench_history(self) -> int: ...

    def act(self, inputs: PolicyInput) -> F64: ...


class Execution(Protocol):
    """How chunks become one action per tick (trainer/chunking.py: `OpenLoop`, `TemporalEnsemble`)."""

    def reset(self) -> None: ...

    def wants(self, tick: int) -> bool: ...

    def add(self, tick: int, chunk: npt.ArrayLike) -> None: ...

    def action(self, tick: int) -> F64: ...


class ChunkRunner:
    """`observe(obs)` -> this tick's action (6 floats, 7 with the gripper command) from a chunk policy run as
    `execution` says.

    Ticks are the ones the runner is asked about, counted from 0 after `reset` (a loop does not ask on a stale
    tick, so its chunks advance with the frames the policy acted on). A tick whose observation has no new wrench
    sample repeats the last one, as a shard's row holds the latest sample at or before its frame. For a policy
    that reads the wrench, the ticks before the sensor's first sample (a sim's first tick: no physics step yet)
    command a zero twist and do not count: a shard drops such rows, so the policy never saw one.

    Args:
        policy: a chunk policy (`ChunkPolicy`), or anything with its `act` and `wrench_history`.
        execution: `OpenLoop(n)` or `TemporalEnsemble(m)`.

    Attributes:
        calls: how many ticks ran the policy since `reset`.
        waited: how many ticks since `reset` held still for the first wrench sample.
    """

    def __init__(self, policy: ChunkActor, execution: Execution) -> None:
        self.policy, self.execution = policy, execution
        self._wrench: deque[F64] = deque(maxlen=max(1, policy.wrench_history))
        self._tick = self.calls = self.waited = 0

    def reset(self) -> None:
        """A new trial: tick 0, no wrench history, no chunks."""
        self._wrench.clear()
        self._tick = self.calls = self.waited = 0
        self.execution.reset()

    def inputs(self, obs: Observation) -> PolicyInput:
        """`obs` as the policy's input, its wrench added to the history first (the history is None until the
        sensor gave a sample: a robot without one)."""
        latest = obs.latest_wrench
        if latest is not None:
            self._wrench.append(latest.as_array())
        elif self._wrench:
            self._wrench.append(self._wrench[-1])
        return observed_input(obs, np.stack(self._wrench) if self._wrench else None)

    def observe(self, obs: Observation) -> F64:
        """This tick's action: the policy run on `obs` where the execution wants a chunk, then the execution's
        action for the tick."""
        tick = self._tick
        inputs = self.inputs(obs)
        if inputs.wrench is None and self.policy.wrench_history:
            self.waited += 1
            return np.zeros(6)
        if self.execution.wants(tick):
            self.execution.add(tick, self.policy.act(inputs))
            self.calls += 1
        self._tick += 1
        return self.execution.action(tick)
