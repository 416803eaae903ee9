"""A tiny study on a 2-core Ray local cluster: the same files and results as the local executor, with a worker
killed mid-task, with a driver killed and rerun, and with a task that fails on every try."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from demotape.lab import ExecutorConfig, ExperimentConfig, LabError, experiment

needs_ray = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None, reason="Ray is not installed (pip install 'demotape[ray]')"
)
POSES = '[{"name": "near", "offset": [0.03, 0.0, 0.0]}, {"name": "side", "offset": [-0.06, 0.05, 0.04]}]'
TINY = {"epochs": 1, "base_width": 8, "image_size": 64}


def _config(out: Path, executor: ExecutorConfig | None = None) -> ExperimentConfig:
    """2 shards, 1 seed, 2 poses x 1 trial of 1 s; no held-out poses."""
    poses = out.parent / "poses.json"
    poses.write_text(POSES)
    return ExperimentConfig(
        out,
        minutes=(0.3, 0.6),
        poses=poses,
        trials=1,
        timeout_s=1.0,
        holdout_poses=None,
        overrides=TINY,
        executor=executor or ExecutorConfig(),
    )


def _measured(study: Path) -> dict[str, Any]:
    """Everything a study measured, without the paths, session ids and timings that differ between two runs."""
    out: dict[str, Any] = {}
    for metrics in sorted(study.glob("runs/*/seed-*/metrics.csv")):
        out[str(metrics.relative_to(study))] = [line.split(",")[1] for line in metrics.read_text().splitlines()]
    for path in sorted(study.glob("deploy/*/seed-*/*/report.json")):
        report = json.loads(path.read_text())
        trials = [(t["pose"], t["trial"], t["success"], t["steps"], t["final_offset_m"]) for t in report["trials"]]
        out[str(path.relative_to(study))] = trials
        files = sorted(p.name for p in path.parent.iterdir() if p.name != "report.json")
        assert files == sorted(Path(t["path"]).name for t in report["trials"]), f"{path.parent}: stray files"
    table = (study / "results.md").read_text().splitlines()
    out["table"] = [line for line in table if line.startswith("| cup-")]
    return out


@pytest.fixture(scope="module")
def local_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    study = tmp_path_factory.mktemp("local") / "study"
    experiment(_config(study), say=lambda line: None)
    return study


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[str]:
    """A 2-core Ray instance for the module; yields its address (for a second driver)."""
    if importlib.util.find_spec("ray") is None:
        pytest.skip("Ray is not installed (pip install 'demotape[ray]')")
    import ray

    ray.init(num_cpus=2, include_dashboard=False, object_store_memory=80 * 1024**2, log_to_driver=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def _recorded(local_study: Path, out: Path) -> Path:
    """A study directory that starts from the local study's recording and shards (their tasks are done)."""
    out.mkdir(parents=True)
    for part in ("recordings", "shards"):
        shutil.copytree(local_study / part, out / part)
    return out


def _busy_ray_workers() -> list[tuple[int, str]]:
    """(pid, title) of the workers of this test's Ray instance (its raylet is a child of this process) that
    run a study task: Ray titles them ray::KEY while they do. Other Ray instances on the machine are left be."""
    import psutil

    found = []
    for p in psutil.Process().children(recursive=True):
        try:
            title = " ".join(p.cmdline()).strip()
        except psutil.Error:
            continue  # ended meanwhile
        if title.startswith(("ray::record", "ray::slice", "ray::train/", "ray::deploy/")):
            found.append((p.pid, title))
    return found


def _kill_when_running(prefixes: list[str], killed: list[str], stop: threading.Event) -> None:
    """SIGKILLs the first Ray worker running a task of each prefix."""
    while prefixes and not stop.is_set():
        for pid, title in _busy_ray_workers():
            match = next((p for p in prefixes if title.startswith(f"ray::{p}")), None)
            if match:
                os.kill(pid, signal.SIGKILL)
                killed.append(title)
                prefixes.remove(match)
        time.sleep(0.01)


@needs_ray
def test_a_ray_study_equals_the_local_study(local_study: Path, ray_cluster: str, tmp_path: Path) -> None:
    said: list[str] = []
    study = tmp_path / "ray"
    rows = experiment(_config(study, ExecutorConfig("ray")), say=said.append)
    assert _measured(study) == _measured(local_study)
    assert [r["default"]["trials"] for r in rows] == [2, 2]
    stages = json.loads((study / "stages.json").read_text())
    assert set(stages) == set(json.loads((local_study / "stages.json").read_text()))
    assert "    done: train/cup-0.6/seed-0 (" in "\n".join(said)
    assert json.loads((study / "results.json").read_text())["failures"] == []


@needs_ray
def test_workers_killed_mid_training_and_mid_trial_are_retried(
    local_study: Path, ray_cluster: str, tmp_path: Path
) -> None:
    study = _recorded(local_study, tmp_path / "killed")
    killed: list[str] = []
    stop = threading.Event()
    prefixes = ["train/cup-0.3/seed-0", "deploy/cup-0.6/seed-0/poses/side/0"]
    killer = threading.Thread(target=_kill_when_running, args=(prefixes, killed, stop))
    killer.start()
    try:
        experiment(_config(study, ExecutorConfig("ray")), say=lambda line: None)
    finally:
        stop.set()
        killer.join()
    assert len(killed) == 2, killed
    assert _measured(study) == _measured(local_study)  # every file in place, no attempt's leftovers


@needs_ray
def test_a_killed_driver_is_rerun_and_resumes(local_study: Path, ray_cluster: str, tmp_path: Path) -> None:
    study = _recorded(local_study, tmp_path / "driver")
    script = (  # a second driver, joining the cluster by its address as --ray-address does
        "import sys; sys.path.insert(0, sys.argv[2]); from test_executor import _config; "
        "from demotape.lab import ExecutorConfig, experiment; from pathlib import Path; "
        "experiment(_config(Path(sys.argv[3]), ExecutorConfig('ray', sys.argv[1])), say=lambda line: None)"
    )
    args = [sys.executable, "-c", script, ray_cluster, str(Path(__file__).parent), str(study)]
    driver = subprocess.Popen(args)
    first = study / "runs" / "cup-0.3" / "seed-0" / "state.json"
    try:
        deadline = time.monotonic() + 300  # a guard against a hang; a loaded machine needs its time
        while not first.exists() and driver.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        driver.kill()
        driver.wait()
    assert first.exists() and not (study / "results.md").exists(), "the driver was not killed mid-study"
    deadline = time.monotonic() + 60
    while _busy_ray_workers() and time.monotonic() < deadline:
        time.sleep(0.1)  # Ray ends a dead driver's tasks; its workers must not write beside the rerun
    said: list[str] = []
    experiment(_config(study, ExecutorConfig("ray")), say=said.append)
    assert "3/5 training cup-0.3 seed 0: done" in said
    assert _measured(study) == _measured(local_study)


@needs_ray
def test_a_task_that_fails_twice_is_reported_and_the_rest_completes(
    local_study: Path, ray_cluster: str, tmp_path: Path
) -> None:
    study = _recorded(local_study, tmp_path / "failing")
    for part in (study / "shards" / "cup-0.3").glob("*.parquet"):
        part.write_bytes(b"not parquet")  # the manifest still reads; training cannot
    said: list[str] = []
    rows = experiment(_config(study, ExecutorConfig("ray")), say=said.append)
    assert "default" not in rows[0] and rows[1]["default"]["trials"] == 2
    failures = json.loads((study / "results.json").read_text())["failures"]
    assert [f["task"] for f in failures] == ["train/cup-0.3/seed-0", "deploy/cup-0.3/seed-0/poses"]
    assert "TrainerError" in failures[0]["error"] and failures[1]["error"].startswith("near/0: not run")
    table = (study / "results.md").read_text()
    assert "## Tasks that failed" in table and "| train/cup-0.3/seed-0 | TrainerError" in table
    assert any("train/cup-0.3/seed-0 failed twice" in line for line in said)


def test_local_worker_processes_give_the_local_study(local_study: Path, tmp_path: Path) -> None:
    study = _recorded(local_study, tmp_path / "pool")
    experiment(_config(study, ExecutorConfig(workers=2)), say=lambda line: None)
    assert _measured(study) == _measured(local_study)
    # Summed over side-by-side tasks, the stage seconds are not the wall clock: the table says so there only.
    assert "add up to more than the study's wall clock" in (study / "results.md").read_text()
    assert "add up to more than" not in (local_study / "results.md").read_text()


def test_the_ray_executor_without_ray_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *args: None)
    with pytest.raises(LabError, match=r"pip install 'demotape\[ray\]'"):
        ExecutorConfig("ray")


def test_executor_settings_name_the_field() -> None:
    with pytest.raises(LabError, match="unknown executor 'dask'; choose from local, ray"):
        ExecutorConfig("dask")
    with pytest.raises(LabError, match=r"address .* needs the ray executor"):
        ExecutorConfig("local", address="auto")
    with pytest.raises(LabError, match="workers must be >= 1"):
        ExecutorConfig(workers=0)
