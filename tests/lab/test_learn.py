"""The learner: `advise` over finished recordings, and `--learn` beside a recording, on a real short session,
real slicing, real (tiny) training and real closed-loop estimates in the sim."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.lab.config import LearnConfig
from demotape.lab.errors import LabError
from demotape.lab.learn import LEARN_JSON, advise_sessions
from demotape.lab.live_learn import LiveLearner
from demotape.recorder import RecordConfig, record_session
from demotape.trainer import Policy

TINY = {"image_size": 32, "base_width": 8}  # preset overrides: a small, fast network
POSE = '[[pose]]\nname = "near"\noffset = [0.03, 0.0, 0.02]\n'


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("learn-rec")
    return record_session(RecordConfig(out_dir=out, minutes=1.2, camera_size=64, seed=3)).path


def _config(out: Path, **changes: object) -> LearnConfig:
    poses = out.parent / "poses.toml"
    poses.write_text(POSE)
    base: dict[str, object] = dict(
        out_dir=out, every_minutes=0.5, epochs=1, trials=1, poses=str(poses), timeout_s=4.0, overrides=TINY, seed=3
    )
    return LearnConfig(**{**base, **changes})  # type: ignore[arg-type]


def _rows(shard: Path) -> list[tuple[str, int, int, str]]:
    columns = ["session_id", "demo_index", "demo_clock_ns", "split"]
    t = pq.read_table(sorted(shard.glob("part-*.parquet")), columns=columns)
    return list(zip(*(t.column(c).to_pylist() for c in t.column_names), strict=True))


def test_advise_trains_a_chain_of_checkpoints_over_the_slices_of_slice(recording: Path, tmp_path: Path) -> None:
    said: list[str] = []
    report = advise_sessions([recording], _config(tmp_path / "advice"), say=said.append)
    assert [c["minutes"] for c in report["checkpoints"]] == [0.5, 1.0, 1.5]  # 1.2 demo minutes: the last holds all
    assert said[0] == "advise: 1.2 demo minutes in 1 session(s): checkpoints at 0.5, 1, 1.5"
    assert len(said) == 4 and all(line.startswith("learn: cup-") for line in said[1:])
    reference = tmp_path / "sliced"
    slice_sessions(SliceConfig((recording,), reference, (0.5, 1.0, 1.5), fps=15.5, seed=3))
    previous = None
    for c in report["checkpoints"]:
        shard = Path(c["shard"])
        assert _rows(shard) == _rows(reference / shard.name)  # the same frames, demos and split as `slice`
        policy = Policy.load(c["policy"])  # a normal run directory's checkpoint
        assert policy.meta["shard"]["name"] == shard.name and policy.meta["train"]["init_from"] == previous
        assert (Path(c["run"]) / "metrics.csv").exists() and (Path(c["run"]) / "loss_curve.png").exists()
        assert c["trials"] == 1 and 0 <= c["successes"] <= 1 and Path(c["report"]).exists()
        assert c["advice"] in ("enough", "keep going") and c["reason"].endswith(c["advice"])
        previous = c["policy"]
    on_disk = json.loads((tmp_path / "advice" / LEARN_JSON).read_text())
    assert on_disk["kind"] == "demotape.learn" and on_disk["sessions"] == [str(recording)]
    assert on_disk["enough_at_minutes"] == report["enough_at_minutes"]
    assert on_disk["policy"] == report["checkpoints"][-1]["policy"]
    with pytest.raises(LabError, match="pass --force"):
        advise_sessions([recording], _config(tmp_path / "advice"))


def test_advise_json_on_the_command_line(recording: Path, tmp_path: Path) -> None:
    (tmp_path / "poses.toml").write_text(POSE)
    out = subprocess.run(
        [sys.executable, "-m", "demotape", "advise", str(recording), "--out", str(tmp_path / "a"), "--every", "0.5",
         "--until", "1", "--epochs", "1", "--no-estimate", "--set", "image_size=32,base_width=8", "--json"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    report = json.loads(out.stdout)
    assert [c["minutes"] for c in report["checkpoints"]] == [0.5, 1.0]  # --until 1 of 1.2 demo minutes
    assert "successes" not in report["checkpoints"][0] and report["enough_at_minutes"] is None
    assert report["checkpoints"][0]["reason"].startswith("no closed-loop estimate")


def test_the_live_learner_checkpoints_while_recording_and_is_ready_after(tmp_path: Path) -> None:
    """Beside a real session: a checkpoint from the growing file's snapshot has exactly the rows `slice` cuts from
    the finished file at the same minutes; the last checkpoint comes once the session ends, and learn.json says
    when its policy was ready."""
    config = _config(tmp_path / "learn", estimate=False)
    lines: list[str] = []
    learner = LiveLearner(config, "cup", say=lines.append)
    # Real time at 3x: 54 s of session clock in about 18 s; a demo ends between 30 s and 54 s (the 0.5 checkpoint).
    record = RecordConfig(out_dir=tmp_path / "rec", minutes=0.9, camera_size=64, seed=3, realtime=True, speed=3.0)
    result = record_session(record, observer=learner.observer, opened=learner.opened)
    # The learner hears of the session's end only from finish(): let its first checkpoint land first (on a loaded
    # machine it may outlast the session, and the end would drop it, as it should).
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and not (tmp_path / "learn" / LEARN_JSON).exists():
        time.sleep(0.5)
    assert learner.finish(result.path) == 0
    report = json.loads((tmp_path / "learn" / LEARN_JSON).read_text())
    minutes = [c["minutes"] for c in report["checkpoints"]]
    assert minutes == [0.5, 1.0], lines
    assert report["sessions"] == [str(result.path)]
    # Ready at the session's end: the checkpoint that finished while it recorded; the whole session's trains after.
    assert report["ready"]["policy"] == report["checkpoints"][0]["policy"] and report["ready"]["minutes"] == 0.5
    assert 0 <= report["ready"]["after_last_demo_s"] < 60
    assert report["policy"] == report["checkpoints"][-1]["policy"] != report["ready"]["policy"]
    assert any(line.startswith("learn: policy ready") for line in lines)
    live = Path(report["checkpoints"][0]["shard"])
    reference = tmp_path / "sliced"
    slice_sessions(SliceConfig((result.path,), reference, (0.5,), fps=15.5, seed=3))
    assert _rows(live) == _rows(reference / "cup-0.5")
    assert Shard(live).manifest["sources"][0]["path"].endswith(result.path.name)  # the session's prefix, by name
    assert not list((tmp_path / "learn" / "snapshot").iterdir())  # each snapshot is dropped once sliced


def test_the_session_ending_stops_the_checkpoint_in_progress() -> None:
    """The live learner's hook in training and estimates: the session's end interrupts them (the last checkpoint
    goes first), any other news waits in the backlog for the loop."""
    import queue as q

    from demotape.lab.live_learn import _SessionEnded, _watch

    inbox: q.Queue[tuple[object, ...]] = q.Queue()
    backlog: list[tuple[object, ...]] = []
    check = _watch(inbox, backlog)
    check("epoch 1/5", 1, 10)  # nothing new: goes on
    inbox.put(("demo", 130.0, 1.0))
    check("epoch 1/5", 2, 10)
    assert backlog == [("demo", 130.0, 1.0)]
    inbox.put(("end", "/x/session.mcap", 2.0))
    with pytest.raises(_SessionEnded) as ended:
        check("trials", 3, 18)
    assert ended.value.message == ("end", "/x/session.mcap", 2.0)
