"""Are two sessions the same recording? Compares every message of two MCAP session files, ignoring only when they
were recorded: each message's log time and its header stamp are taken relative to the file's first message.

For checking that a change leaves what demotape records alone: record the same seed with the old code and the
new (`demotape record --out A --minutes 1.5 --seed 3 --camera-size 96 --perturb 0.3`, then into B) and run

    python tools/same_session.py A/*.mcap B/*.mcap

It prints the message counts, the messages that differ per topic and the session metadata keys that differ
(the session id, start time and output directory always do), and exits 1 when any message differs.
"""

from __future__ import annotations

import argparse
import struct
import sys
from pathlib import Path

from mcap.reader import make_reader

# Every demotape topic but the std_msgs ones (Bool: the record button, the intervention flag; String: /events,
# /scene), which have no header, starts with a std_msgs/Header: after the 4-byte CDR encapsulation, stamp.sec
# (int32) and stamp.nanosec (uint32).
_HEADERLESS = "std_msgs/msg/"


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    out = []
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            data, stamp = message.data, 0
            if not (schema is not None and schema.name.startswith(_HEADERLESS)) and len(data) >= 12:
                sec, nsec = struct.unpack_from("<iI", data, 4)
                stamp, data = sec * 10**9 + nsec, data[:4] + data[12:]
            out.append((channel.topic, message.log_time, stamp, data))
    if not out:
        return out
    t0, s0 = out[0][1], out[0][2]
    return [(topic, t - t0, s - s0 if s else 0, d) for topic, t, s, d in out]


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    args = parser.parse_args()
    a, b = _messages(args.a), _messages(args.b)
    differ: dict[str, int] = {}
    for x, y in zip(a, b, strict=False):
        if x != y:
            differ[x[0]] = differ.get(x[0], 0) + 1
    print(f"messages: {len(a)} and {len(b)}; differing per topic: {differ or 'none'}")
    ma, mb = _metadata(args.a), _metadata(args.b)
    for name in sorted(set(ma) | set(mb)):
        for key in sorted(set(ma.get(name, {})) | set(mb.get(name, {}))):
            if ma.get(name, {}).get(key) != mb.get(name, {}).get(key):
                print(f"metadata {name}.{key} differs")
    return 1 if differ or len(a) != len(b) else 0


if __name__ == "__main__":
    sys.exit(main())
