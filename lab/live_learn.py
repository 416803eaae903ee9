"""The learner beside a recording (`record --learn`, `teleop --learn`): `LiveLearner` runs a `learn.Learner` in
its own spawned, niced process; the session's writer thread tells it where each demo ends (`DemoClock`), and at
each checkpoint it slices a snapshot of the growing `.part` (see learn.py and docs/lab.md)."""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import queue
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from .config import LearnConfig
from .errors import LabError
from .learn import Learner, session_facts


class DemoClock:
    """A tick observer (the writer thread) that tells the learner where each demo ends on the demo clock.

    The demo clock of a session starts at its first frame (docs/dataset.md); a demo ends at the first tick
    with the record button off after one with it on. Each end is sent as ("demo", clock [s], wall time);
    the learner's lines and checkpoints come back through `inbox` and go to `say` and `on_checkpoint` here,
    where the terminal and the live view are.
    """

    def __init__(
        self,
        outbox: Any,
        inbox: Any,
        say: Callable[[str], None],
        on_checkpoint: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self._outbox = outbox
        self._inbox = inbox
        self._say = say
        self._on_checkpoint = on_checkpoint
        self._first: int | None = None
        self.on = False
        self.last_end_wall: float | None = None  # when the last demo ended [s, time.time()]

    def __call__(self, tick: Any, jpeg: bytes | None) -> None:
        if self._first is None:
            self._first = tick.stamp
        if self.on and not tick.recording:
            self.last_end_wall = time.time()
            self._outbox.put(("demo", (tick.stamp - self._first) / 1e9, self.last_end_wall))
        self.on = tick.recording
        self.relay()

    def relay(self) -> None:
        """Hands the learner's lines so far to `say`, its checkpoints to `on_checkpoint`."""
        while True:
            try:
                kind, value = self._inbox.get_nowait()
            except queue.Empty:
                return
            if kind == "line":
                self._say(value)
            elif self._on_checkpoint is not None:
                self._on_checkpoint(value)


class LiveLearner:
    """The learner in its own process, at lower priority, beside a session being recorded.

    Pass `observer` and `opened` to the session (`record_session`, `teleop_session`); once the session file
    is finished, `finish(path)` hands the learner the whole session for its last checkpoint and waits for it.
    """

    def __init__(
        self,
        config: LearnConfig,
        task: str,
        say: Callable[[str], None] = print,
        on_checkpoint: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        ctx = mp.get_context("spawn")  # a fresh interpreter: no MuJoCo, EGL or writer state of this process
        self._to_learner: Any = ctx.Queue()
        self._from_learner: Any = ctx.Queue()
        self.observer = DemoClock(self._to_learner, self._from_learner, say, on_checkpoint)
        self._process = ctx.Process(
            target=_live_main, args=(config, task, self._to_learner, self._from_learner), name="demotape-learner"
        )
        self._process.start()

    def opened(self, part: Path) -> None:
        """The session's growing file (`NAME.mcap.part`)."""
        self._to_learner.put(("open", str(part)))

    def finish(self, path: Path) -> int:
        """Tells the learner the session is complete at `path` and waits for it to end, relaying its lines;
        returns its exit code (0: learn.json complete). A demo still on at the end ended with the session."""
        clock = self.observer
        last_demo = time.time() if clock.on or clock.last_end_wall is None else clock.last_end_wall
        self._to_learner.put(("end", str(path), last_demo))
        try:
            while self._process.is_alive():
                self._process.join(0.2)
                self.observer.relay()
        except KeyboardInterrupt:
            self._process.terminate()
            self._process.join()
            raise
        self.observer.relay()
        return int(self._process.exitcode or 0)

    def stop(self) -> None:
        """Ends the learner without a last checkpoint (the session failed)."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()


def _live_main(config: LearnConfig, task: str, inbox: Any, outbox: Any) -> None:
    """The learner process: a checkpoint at the first demo end past each `every_minutes` of demo clock, and
    the last one on the whole session once it is finished."""
    import signal

    import torch

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the recording's; the parent ends this process
    with contextlib.suppress(OSError):
        os.nice(10)  # below the recording: the loop keeps its rate
    torch.set_num_threads(config.threads or 1)
    learner = Learner(
        config,
        task,
        [],
        say=lambda line: outbox.put(("line", line)),
        on_checkpoint=lambda entry: outbox.put(("checkpoint", entry)),
    )
    try:
        _live_loop(learner, inbox, torch)
    except LabError as err:
        learner.say(f"learn: stopped: {err}")
        raise SystemExit(2) from None


class _SessionEnded(Exception):
    """The session ended while a checkpoint trained or ran its estimate: the last checkpoint goes first."""

    def __init__(self, message: tuple[Any, ...]) -> None:
        super().__init__("the session ended")
        self.message = message


def _watch(inbox: Any, backlog: list[tuple[Any, ...]]) -> Callable[[str, int, int], None]:
    """A progress hook for training and estimates that ends them when the session has ended (other news is
    kept in `backlog` for the loop): the policy is wanted now, not the checkpoint in progress."""

    def check(stage: str, done: int, total: int) -> None:
        while True:
            try:
                message = inbox.get_nowait()
            except queue.Empty:
                return
            if message[0] == "end":
                raise _SessionEnded(message)
            backlog.append(message)

    return check


def _live_loop(learner: Learner, inbox: Any, torch: Any) -> None:
    from demotape.recorder.recover import recover

    config = learner.config
    part: Path | None = None
    due = config.every_minutes
    backlog: list[tuple[Any, ...]] = []
    learner.progress = _watch(inbox, backlog)
    while True:
        message = backlog.pop(0) if backlog else inbox.get()
        # Catch up: a checkpoint that took longer than the demos goes on with the latest news, not a backlog.
        pending = [message, *backlog]
        backlog.clear()
        while True:
            try:
                pending.append(inbox.get_nowait())
            except queue.Empty:
                break
        for m in pending:
            if m[0] == "open":
                part = Path(m[1])
                learner.sessions = [str(part)]
        end = next((m for m in pending if m[0] == "end"), None)
        if end is not None:
            _last_checkpoint(learner, Path(end[1]), end[2], torch)
            return
        demos = [m for m in pending if m[0] == "demo"]
        if not demos or part is None or demos[-1][1] < due * 60:
            continue
        clock_s, wall = demos[-1][1], demos[-1][2]
        minutes = round(config.every_minutes * math.floor(clock_s / 60 / config.every_minutes + 1e-9), 6)
        time.sleep(max(0.0, wall + 1.5 - time.time()))  # the writer hands a chunk to the OS within 0.5 s
        # Named as the session will be: the shard's source is that session's prefix (its id, its name).
        snapshot = config.out_dir / "snapshot" / part.name.removesuffix(".part")
        snapshot.parent.mkdir(parents=True, exist_ok=True)
        recover(part, snapshot, force=True)
        try:
            (shard,) = learner.slice([snapshot], [minutes])
        finally:
            snapshot.unlink(missing_ok=True)
        try:
            learner.checkpoint(shard, minutes)
        except _SessionEnded as ended:
            name = learner.shard_name(minutes)
            learner.say(f"learn: the session ended during checkpoint {name}: left for the last one")
            _last_checkpoint(learner, Path(ended.message[1]), ended.message[2], torch)
            return
        due = minutes + config.every_minutes


def _last_checkpoint(learner: Learner, path: Path, last_demo_wall: float, torch: Any) -> None:
    """The session is over. The policy ready now is the latest checkpoint's: a short continuation of it onto
    the newest demos made it worse (measured beside a real-time session: one part epoch took an 18/18
    checkpoint to 8/18 at the recipe's rate, 15/18 at a tenth of it). Then the whole session's checkpoint
    trains its full epochs from it on every core, and is the learner's last word (`policy`)."""
    config = learner.config
    learner.sessions = [str(path)]
    learner.progress = None  # nothing more to wait for
    torch.set_num_threads(os.cpu_count() or 1)  # the session is over: the learner has the machine
    if learner.checkpoints:
        _ready(learner, learner.checkpoints[-1], time.time() - last_demo_wall)
    _, seconds = session_facts(path)
    minutes = replace(config, until_minutes=None).checkpoints(seconds / 60.0)[-1]  # the live learner's: all
    if learner.checkpoints and minutes <= learner.checkpoints[-1]["minutes"] + 1e-9:
        return
    learner.say(f"learn: {learner.shard_name(minutes)}, the whole session, trains next ({config.epochs} epochs)")
    (shard,) = learner.slice([path], [minutes])
    entry = learner.train(shard, minutes)
    if learner.ready is None:  # no checkpoint finished while recording: this one is the first policy
        _ready(learner, entry, entry["trained_at"] - last_demo_wall)
    learner.conclude(entry)


def _ready(learner: Learner, entry: dict[str, Any], after_s: float) -> None:
    after_s = max(0.0, after_s)  # a demo still on at the end ended with the session, a moment ago
    learner.ready = {"policy": entry["policy"], "minutes": entry["minutes"], "after_last_demo_s": round(after_s, 2)}
    learner.write()
    learner.say(
        f"learn: policy ready {after_s:.0f} s after the last demo ended: {entry['policy']} "
        f"(the first {entry['minutes']:g} demo minutes)"
    )
