"""Record a short sim session through the library API, then read it back with plain mcap + rosbags.

    python examples/record_and_read.py [OUT_DIR]

Shows the two halves a user touches: `demotape.recorder.record_session` and reading a demotape file with
nothing but the ecosystem's libraries (no demotape import needed on the reading side).
"""

from __future__ import annotations

import sys
from itertools import pairwise
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from demotape.recorder import RecordConfig, record_session


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "recordings")
    result = record_session(RecordConfig(out_dir=out, minutes=0.5, seed=7))
    print(f"wrote {result.path}: {result.frames} frames, {result.demos} demos")

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    button, twists = [], []
    with open(result.path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=["/teleop/recording", "/teleop/twist"]):
            msg = typestore.deserialize_cdr(message.data, schema.name)
            if channel.topic == "/teleop/recording":
                button.append((message.log_time, msg.data))
            else:
                twists.append((message.log_time, msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z))
    presses = sum(1 for (_, a), (_, b) in pairwise(button) if b and not a) + int(button[0][1])
    speeds = np.linalg.norm(np.array(twists)[:, 1:], axis=1)
    print(f"record button pressed {presses} times; peak commanded linear speed {speeds.max():.3f} m/s")


if __name__ == "__main__":
    main()
