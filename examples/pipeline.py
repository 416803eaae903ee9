"""Record -> slice -> train -> replay with the Python API, in a page.

    python examples/pipeline.py OUT_DIR [--tiny]

--tiny runs everything at toy size (the test suite does this); without it the sizes are the quickstart's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from demotape.dataset import SliceConfig, slice_sessions
from demotape.player import ReplayConfig, replay
from demotape.recorder import RecordConfig, record_session
from demotape.trainer import Policy, TrainConfig, train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path)
    parser.add_argument("--tiny", action="store_true")
    args = parser.parse_args()
    minutes, size, epochs = (0.5, 64, 1) if args.tiny else (3.0, 96, 8)

    session = record_session(RecordConfig(out_dir=args.out / "recordings", minutes=minutes, seed=1))
    print(f"recorded {session.path} ({session.demos} demos, {session.recorded_s:.0f} s on the record button)")

    (shard,) = slice_sessions(SliceConfig((session.path,), args.out / "shards", (minutes,), fps=10.0))
    print(f"sliced {shard.name}: {shard.images} images, {shard.train_images} for training")

    run = train(TrainConfig(shard.path, args.out / "run", epochs=epochs, image_size=size), say=print)
    policy = Policy.load(run.run_dir / "model.pt")
    print(
        f"trained: best epoch {run.best_epoch}, validation loss {run.best_val_loss:.3f}; "
        f"policy takes {policy.image_size} px images"
    )

    result = replay(ReplayConfig((session.path,), run.run_dir / "model.pt", args.out / "replay"))
    print(
        f"replayed {result.report['frames']} frames: linear cosine {result.report['cosine_linear']:.2f}; "
        f"open {result.rrd_path} with `rerun`"
    )


if __name__ == "__main__":
    main()
