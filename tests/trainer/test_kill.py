"""SIGKILL in the middle of training: `--resume` continues from the last completed epoch, nothing is half written.

That a resumed run equals an uninterrupted one is test_train.py's (an in-process interrupt); this is the real kill.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from demotape.trainer import Policy

SCRIPT = """
import sys
from pathlib import Path
from demotape.trainer import TrainConfig, train
shard, out, resume = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == "1"
train(TrainConfig(shard, out, epochs=3, batch_size=8, image_size=64, base_width=8, hidden=32, reduce_channels=8,
                  lr=3e-3, resume=resume), say=lambda line: None)
"""


def _rows(run: Path) -> list[dict[str, str]]:
    path = run / "metrics.csv"
    return list(csv.DictReader(path.read_text().splitlines())) if path.exists() else []


def _losses(rows: list[dict[str, str]]) -> list[tuple[str, str]]:
    return [(r["epoch"], r["train_loss"], r["val_loss"]) for r in rows]


def test_sigkill_mid_epoch_loses_at_most_that_epoch(toy_shard: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    child = subprocess.Popen([sys.executable, "-c", SCRIPT, str(toy_shard), str(run), "0"])
    try:
        deadline = time.monotonic() + 240
        while len(_rows(run)) < 1 and child.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(child.pid, signal.SIGKILL)  # epoch 1 is on disk; epoch 2 is running
    finally:
        child.wait()
    before = _rows(run)
    assert len(before) in (1, 2), "the kill came too late to test anything"
    # Whatever the moment, what is on disk is whole: no temporaries, checkpoints load.
    assert not [p.name for p in run.iterdir() if ".tmp" in p.name]
    assert Policy.load(run / "model.pt").meta["epoch"] >= 1
    resumed = subprocess.run([sys.executable, "-c", SCRIPT, str(toy_shard), str(run), "1"], timeout=600)
    assert resumed.returncode == 0
    after = _rows(run)
    assert [r["epoch"] for r in after] == ["1", "2", "3"]
    assert _losses(after)[: len(before)] == _losses(before)  # completed epochs are kept, not redone
