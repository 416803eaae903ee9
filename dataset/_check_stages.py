"""The stage rules of `demotape check` for a staged task's sessions (`[[stage]]`, docs/tasks.md), on the stage
events `record` wrote (`_check_stage_read`), and the stage summary `check` reports: demos that reached every
stage, per stage how many reached it, the median time it took and how many stopped there.

A session of a task without stages has no `StageTrack`: no rule here finds anything and no summary is made.
The share threshold is `CheckConfig.min_stage_success`; the rest have none.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from demotape.recorder.config import CheckConfig

from ._check_read import CheckInput, Finding
from ._check_stage_read import DemoStages, StageTrack


def _stages_said(track: StageTrack) -> str:
    return f"{len(track.stages)} stage{'' if len(track.stages) == 1 else 's'}"


def _where(track: StageTrack, d: DemoStages) -> str:
    """How a demo that did not finish stopped: "stopped at lift (stage 2 of 3)", out of time or not."""
    names = [s.name for s in track.stages]
    k = names.index(d.stopped_at) if d.stopped_at in names else len(d.done)
    at = f"{d.stopped_at} (stage {k + 1} of {len(names)})"
    if not d.out_of_time:
        return f"ended at {at}"
    limit = track.stages[k].time_limit_s if k < len(names) else None
    return f"ran out of time at {at}" + (f", past its {limit:g} s limit" if limit is not None else "")


def stages_per_demo(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """`no_stage_events`: a staged task's session with no stage events (a recorder before stages were tracked),
    or one demo of it without any; `stage_not_reached`: a kept demo that did not finish every stage."""
    track = c.stages
    if track is None or not track.demos:
        return []
    if not track.recorded:
        return [
            Finding(
                "no_stage_events",
                f"the task has {_stages_said(track)} but the session has no stage events (recorded before "
                "`record` tracked stages): its demos' stages are not judged",
            )
        ]
    out = []
    for demo, d in zip(c.recorded, track.demos, strict=True):
        if d.dropped or d.finished:
            continue
        start, end = c.seconds(demo[0]), c.seconds(demo[1])
        if not d.events:
            detail = "no stage events in this demo: its stages are not judged"
            out.append(Finding("no_stage_events", detail, d.demo, start, end, True))
            continue
        done = "; ".join(f"{name} done{'' if s is None else f' in {s:.2f} s'}" for name, s in d.done) or "none done"
        detail = f"{_where(track, d)}: {done}"
        out.append(Finding("stage_not_reached", detail, d.demo, start, end, True))
    return out


def stage_success(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """`low_stage_success`: fewer than `min_stage_success` of the session's demos with stage events (dropped ones
    included: the share is the recording's, what the teacher or person achieved) reached every stage."""
    track = c.stages
    if track is None or not track.recorded:
        return []
    judged = [d for d in track.demos if d.events]
    k = sum(d.finished for d in judged)
    if k >= config.min_stage_success * len(judged):
        return []
    return [
        Finding(
            "low_stage_success",
            f"{k} of {len(judged)} demos reached every stage ({k / len(judged):.0%}), below "
            f"{config.min_stage_success:.0%}",
        )
    ]


def stage_summary(track: StageTrack) -> dict[str, Any]:
    """What `check` reports of a staged session's stages (`--json`'s `stages`).

    Returns:
        `stages` (names, in order), `demos` (recorded), `judged` (with stage events), `finished` (of those, the
        ones that reached every stage), `share` (finished / judged; None without any), `dropped`, `kept` and
        `kept_finished` (the same for the demos the edits keep), and `per_stage`: per stage `stage`, `reached`
        (judged demos that finished it), `median_s` (the median time it took [s]; None where none did),
        `stopped` (judged demos that stopped there) and `out_of_time` (of those, stopped past its time limit).
    """
    judged = [d for d in track.demos if d.events]
    kept = [d for d in judged if not d.dropped]
    per_stage = []
    for stage in track.stages:
        times = [s for d in judged for name, s in d.done if name == stage.name and s is not None]
        stopped = [d for d in judged if d.stopped_at == stage.name]
        per_stage.append(
            {
                "stage": stage.name,
                "reached": sum(any(name == stage.name for name, _ in d.done) for d in judged),
                "median_s": round(float(np.median(times)), 3) if times else None,
                "stopped": len(stopped),
                "out_of_time": sum(d.out_of_time for d in stopped),
            }
        )
    finished = sum(d.finished for d in judged)
    return {
        "stages": [s.name for s in track.stages],
        "demos": len(track.demos),
        "judged": len(judged),
        "finished": finished,
        "share": finished / len(judged) if judged else None,
        "dropped": sum(d.dropped for d in track.demos),
        "kept": len(kept),
        "kept_finished": sum(d.finished for d in kept),
        "per_stage": per_stage,
    }


STAGE_RULES: tuple[Callable[[CheckInput, CheckConfig], list[Finding]], ...] = (stages_per_demo, stage_success)
