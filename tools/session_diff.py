"""Compare two session MCAP files message by message (topic, log time, bytes), and their metadata records.

    python tools/session_diff.py A.mcap B.mcap

Prints the first differences and exits 1 where the files differ. The fields every session has its own value of
(`session_id`, `started_at`) are left out, and log times and header stamps are compared relative to each file's
first message (the sim clock starts at the real start time), so two recordings of one seed compare equal.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

from mcap.reader import make_reader

_OWN = {"session_id", "started_at"}  # wall-clock or random per session


def _read(path: Path) -> tuple[list[tuple[str, int, bytes]], dict[str, dict[str, str]], list[str]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        messages = [(ch.topic, m.log_time, bytes(m.data)) for _, ch, m in reader.iter_messages(log_time_order=False)]
        meta = {r.name: {k: v for k, v in r.metadata.items() if k not in _OWN} for r in reader.iter_metadata()}
        attachments = [f"{a.name}:{a.data.hex()}" for a in reader.iter_attachments()]
    t0 = messages[0][1] if messages else 0
    return [(t, s - t0, _relative(t, d, t0)) for t, s, d in messages], meta, attachments


def _relative(topic: str, data: bytes, t0: int) -> bytes:
    """A message's bytes with its ROS header stamp (little-endian CDR: 4 bytes, then int32 sec, uint32 nanosec)
    made relative to the file's first log time."""
    if topic in ("/teleop/recording", "/events", "/scene"):  # no header
        return data
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return data[:4] + struct.pack("<q", sec * 1_000_000_000 + nsec - t0) + data[12:]


def main(a: str, b: str) -> int:
    ma, meta_a, att_a = _read(Path(a))
    mb, meta_b, att_b = _read(Path(b))
    diffs = []
    if len(ma) != len(mb):
        diffs.append(f"message counts differ: {len(ma)} vs {len(mb)}")
    for i, (x, y) in enumerate(zip(ma, mb, strict=False)):
        if x != y:
            diffs.append(f"message {i}: {x[0]} at +{x[1]} ns vs {y[0]} at +{y[1]} ns ({len(x[2])} vs {len(y[2])} B)")
    for name in sorted(set(meta_a) | set(meta_b)):
        for key in sorted(set(meta_a.get(name, {})) | set(meta_b.get(name, {}))):
            va, vb = meta_a.get(name, {}).get(key), meta_b.get(name, {}).get(key)
            if va != vb:
                diffs.append(f"metadata {name}.{key}: {str(va)[:80]!r} vs {str(vb)[:80]!r}")
    if att_a != att_b:
        diffs.append("attachments differ")
    print(f"{len(ma)} messages compared; {len(diffs)} differences")
    for line in diffs[:20]:
        print("  " + line)
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
