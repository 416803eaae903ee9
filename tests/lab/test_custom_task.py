"""A task spec that no code knows (tests/data/tasks/green_box.toml, written from docs/tasks.md): it records,
slices, trains and deploys with no code change, and its policy keeps to its own task."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from demotape.dataset import SliceConfig, slice_sessions
from demotape.lab import DeployConfig, LabError, deploy
from demotape.recorder import RecordConfig, record_session
from demotape.robot import load_task
from demotape.trainer import Policy, TrainConfig, train

SPEC = Path(__file__).parent.parent / "data" / "tasks" / "green_box.toml"


def _session_meta(path: Path) -> dict[str, str]:
    with open(path, "rb") as f:
        records = [m for m in make_reader(f).iter_metadata() if m.name == "demotape.session"]
    return {k: v for m in records for k, v in m.metadata.items()}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    out = tmp_path_factory.mktemp("green-box")
    rec = record_session(RecordConfig(out / "rec", minutes=0.6, seed=0, camera_size=64, task=str(SPEC)))
    assert rec.demos >= 2
    (shard,) = slice_sessions(SliceConfig((rec.path,), out / "shards", (1.0,), val_fraction=0.5, name="green-box"))
    config = TrainConfig(
        shard.path, out / "run", epochs=1, image_size=32, batch_size=8, base_width=8, hidden=16, reduce_channels=8
    )
    train(config, say=lambda line: None)
    return rec.path, out / "run" / "model.pt"


def test_the_session_carries_the_whole_spec(trained: tuple[Path, Path]) -> None:
    meta = _session_meta(trained[0])
    task = load_task(SPEC)
    assert meta["task"] == "green-box" and meta["task_digest"] == task.digest()
    assert json.loads(meta["task_spec"])["goal"]["standoff_m"] == 0.30


def test_its_policy_deploys_in_its_own_task_by_default(trained: tuple[Path, Path], tmp_path: Path) -> None:
    policy = Policy.load(trained[1])
    assert policy.meta["task"]["name"] == "green-box" and policy.meta["task"]["digest"] == load_task(SPEC).digest()
    report = deploy(DeployConfig(trained[1], tmp_path, trials=1, timeout_s=1.0, camera_size=64))
    assert report["overall"]["trials"] == 2  # the spec's own two poses
    assert [t["pose"] for t in report["trials"]] == ["near", "far"]
    assert report["task"] == {"name": "green-box", "digest": load_task(SPEC).digest()}
    assert _session_meta(Path(report["trials"][0]["path"]))["task"] == "green-box"


def test_another_task_is_refused_unless_forced(trained: tuple[Path, Path], tmp_path: Path) -> None:
    with pytest.raises(LabError, match=r"trained on task 'green-box', not 'cup'.*--force-task"):
        deploy(DeployConfig(trained[1], tmp_path / "a", trials=1, timeout_s=0.5, camera_size=64, task="cup"))
    config = DeployConfig(
        trained[1], tmp_path / "b", trials=1, timeout_s=0.5, camera_size=64, task="cup", force_task=True
    )
    assert deploy(config)["overall"]["trials"] == 9
