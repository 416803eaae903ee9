"""A study's task graph, its critical path, and its wall time on N cores, from measured per-stage times.

The graph is the one `demotape experiment` runs (`experiment.plan` on an empty directory: record, slice,
a training per shard and seed, a task per trial, a report per deployment, each with the cores it asks for).
Each task takes its stage's time from a stages.json (default: docs/results/stages.json, the committed
3-seed fast study); a deployment's time is shared evenly by its trials. The schedule is Ray's in spirit:
a task starts as soon as its inputs are done and its cores are free, ready tasks in graph order, later
ones filling cores the earlier ones leave. Nothing is run but the planning.

    python tools/study_schedule.py [--stages docs/results/stages.json] [--seeds 3] [--cores 2,8,64]
        [--train-cpus 2]
"""

from __future__ import annotations

import argparse
import heapq
import json
import tempfile
from pathlib import Path

from demotape.lab import ExecutorConfig, ExperimentConfig, Task, plan

ROOT = Path(__file__).resolve().parent.parent


def graph(seeds: int, train_cpus: int) -> list[Task]:
    """The fast study's tasks, as `experiment` plans them from scratch."""
    with tempfile.TemporaryDirectory() as tmp:
        config = ExperimentConfig(Path(tmp), seeds=seeds, executor=ExecutorConfig(train_cpus=train_cpus))
        tasks, _, _ = plan(config, say=lambda line: None)
    return tasks


def durations(tasks: list[Task], times: dict[str, float]) -> dict[str, float]:
    """Each task's seconds: its stage's, a deployment's split evenly over its trials (its report: 0)."""
    per_stage: dict[str, int] = {}
    for t in tasks:
        if t.stage and t.stage != t.key:
            per_stage[t.stage] = per_stage.get(t.stage, 0) + 1
    out = {}
    for t in tasks:
        if t.stage is None or (t.stage == t.key and t.stage in per_stage):
            out[t.key] = 0.0  # a deployment's report
        else:
            out[t.key] = times[t.stage] / per_stage.get(t.stage, 1)
    return out


def critical_path(tasks: list[Task], took: dict[str, float]) -> tuple[float, list[str]]:
    """The longest chain of dependent tasks: (its seconds, its keys)."""
    finish: dict[str, tuple[float, list[str]]] = {}
    for t in tasks:  # in graph order: every input comes first
        before = max((finish[k] for k in t.needs()), default=(0.0, []), key=lambda f: f[0])
        finish[t.key] = (before[0] + took[t.key], [*before[1], t.key])
    return max(finish.values(), key=lambda f: f[0])


def schedule(tasks: list[Task], took: dict[str, float], cores: int) -> float:
    """Wall time [s] on `cores` cores: greedy, in graph order, a task once its inputs are done and its
    cores free (a task asking for more than there are takes them all)."""
    done: set[str] = set()
    waiting = list(tasks)
    running: list[tuple[float, int, str, int]] = []  # (ends at, order, key, cores)
    now, free, started = 0.0, cores, 0
    while waiting or running:
        for t in list(waiting):
            need = min(t.cpus, cores)
            if need <= free and all(k in done for k in t.needs()):
                waiting.remove(t)
                free -= need
                heapq.heappush(running, (now + took[t.key], started, t.key, need))
                started += 1
        now, _, key, need = heapq.heappop(running)
        done.add(key)
        free += need
    return now


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stages", type=Path, default=ROOT / "docs" / "results" / "stages.json")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--cores", default="2,8,64")
    parser.add_argument("--train-cpus", type=int, default=2, help="cores (threads) a training asks for (default: 2)")
    args = parser.parse_args()
    times = json.loads(args.stages.read_text())
    tasks = graph(args.seeds, args.train_cpus)
    took = durations(tasks, times)
    kinds: dict[str, list[Task]] = {}
    for t in tasks:
        kind = "trial" if t.stage and t.stage != t.key else t.key.split("/")[0]
        kinds.setdefault("report" if kind == "deploy" else kind, []).append(t)
    print(f"graph of the fast study, {args.seeds} seed(s): {len(tasks)} tasks")
    for kind, ts in kinds.items():
        cores = sorted({t.cpus for t in ts})
        print(f"  {kind}: {len(ts)} tasks, {sum(took[t.key] for t in ts):.0f} s, {cores} core(s) each")
    length, path = critical_path(tasks, took)
    print(f"critical path: {length:.0f} s ({length / 60:.1f} min):")
    for key in path:
        print(f"  {key}: {took[key]:.1f} s")
    sequential = sum(took.values())
    print(f"in sequence (one process): {sequential:.0f} s ({sequential / 60:.1f} min)")
    for cores in (int(c) for c in args.cores.split(",")):
        wall = schedule(tasks, took, cores)
        print(f"on {cores} cores: {wall:.0f} s ({wall / 60:.1f} min), {sequential / wall:.1f}x the sequence")


if __name__ == "__main__":
    main()
