"""Benchmark: the Ray executor's overhead on a tiny study, in seconds, against the local one.

The study is the test suite's (tests/player/test_executor.py): a 0.6-minute recording, 2 shards, a 1-epoch
width-8 model at 64 px, 2 poses x 1 trial of 1 s, one seed. Each run starts from an empty directory; the
Ray run includes starting and stopping its local Ray instance (`--workers` cores), which is most of what
it costs. The baseline is the same study with `--executor local`, in the same run; `--repeats` runs of
each, alternating, medians. Both must give the same trials.

    python benchmarks/study_executors.py [--repeats 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from demotape.lab import ExecutorConfig, ExperimentConfig, experiment

POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "side", "offset": [-0.06, 0.05, 0.04]}]'


def tiny(out: Path, executor: ExecutorConfig) -> ExperimentConfig:
    poses = out.parent / "poses.json"
    poses.write_text(POSES)
    overrides = {"epochs": 1, "base_width": 8, "image_size": 64}
    return ExperimentConfig(
        out,
        minutes=(0.3, 0.6),
        poses=poses,
        trials=1,
        timeout_s=1.0,
        holdout_poses=None,
        overrides=overrides,
        executor=executor,
    )


def trials(study: Path) -> list[tuple[str, int, float]]:
    out = []
    for path in sorted(study.glob("deploy/*/seed-*/*/report.json")):
        out += [(t["pose"], t["steps"], t["final_offset_m"]) for t in json.loads(path.read_text())["trials"]]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2, help="cores of the Ray instance (default: 2)")
    args = parser.parse_args()
    executors = {"local": ExecutorConfig(), "ray": ExecutorConfig("ray", workers=args.workers)}
    seconds: dict[str, list[float]] = {name: [] for name in executors}
    found: dict[str, list[tuple[str, int, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            for name, executor in executors.items():
                study = Path(tmp) / f"{name}-{k}" / "study"
                study.parent.mkdir()
                start = time.perf_counter()
                experiment(tiny(study, executor), say=lambda line: None)
                seconds[name].append(time.perf_counter() - start)
                found[name] = trials(study)
    local, ray = statistics.median(seconds["local"]), statistics.median(seconds["ray"])
    same = found["local"] == found["ray"]
    print(
        f"tiny study, median of {args.repeats}: local {local:.1f} s, ray ({args.workers} cores, start included) "
        f"{ray:.1f} s: overhead {ray - local:+.1f} s ({ray / local:.2f}x); same trials: {same}"
    )


if __name__ == "__main__":
    main()
