"""Golden sessions: the recorded values of a session, compared with a committed reference within a tolerance.

A golden test pins what must not change when the code does: which topics a session holds, how many messages, their
stamps, their strings and flags exactly, and every float within `FLOAT_TOL` in its own unit (m, rad, m/s, rad/s,
unitless quaternion components). It does not pin the last bit of a float: numpy, MuJoCo and torch pick SIMD kernels
per CPU (numpy's AVX512 trigonometry differs from its AVX2 one in the last place), so the same code on another host
records values one or a few ulp apart, and a hash of their bytes would call that a change. Images are left out
(JPEG bytes follow the renderer and the encoder, and the other tests look at images).

Messages are decoded by mcap-ros2-support, a reader independent of demotape's. How to refresh a reference on purpose:
CONTRIBUTING.md ("Golden tests").
"""

from __future__ import annotations

import gzip
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

# 1e-9 in each value's unit: a thousand times the few-ulp differences seen between an AVX2 and an AVX512 host over a
# 12-second session, a millionth of the smallest change that matters (a millimetre, a milliradian).
FLOAT_TOL = 1e-9
FORMAT = "demotape golden session 1"
IMAGE_TOPICS = frozenset({"/camera/image/compressed"})


@dataclass(frozen=True)
class TopicValues:
    """One topic's messages, flattened: log times relative to the session's first message [ns], and per message
    its exact values (ints, bools, strings, header stamps relative to the same origin [ns]) and its floats."""

    fields: list[str]  # the float fields' paths, from the first message ("pose.position.x")
    log_ns: list[int]
    exact: list[list[Any]]
    floats: list[list[float]]


def _flatten(value: Any, path: str, t0: int, exact: list[Any], floats: list[float], fields: list[str]) -> None:
    if isinstance(value, float):
        floats.append(value)
        fields.append(path)
    elif isinstance(value, bool | int | str):
        exact.append(value)
    elif isinstance(value, bytes | bytearray | memoryview):
        exact.append(bytes(value).hex())
    elif isinstance(value, list | tuple):
        exact.append(len(value))
        for i, item in enumerate(value):
            _flatten(item, f"{path}[{i}]", t0, exact, floats, fields)
    elif hasattr(value, "sec") and hasattr(value, "nanosec"):  # builtin_interfaces/Time: exact, relative
        exact.append(int(value.sec) * 1_000_000_000 + int(value.nanosec) - t0)
    else:
        for slot in value.__slots__:
            _flatten(getattr(value, slot), f"{path}.{slot}" if path else slot, t0, exact, floats, fields)


def session_values(path: Path) -> dict[str, TopicValues]:
    """Every non-image topic of a session file, in file order, decoded by mcap-ros2-support."""
    out: dict[str, TopicValues] = {}
    t0: int | None = None
    with open(path, "rb") as f:
        for _, channel, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            log_time_order=False
        ):
            t0 = message.log_time if t0 is None else t0
            if channel.topic in IMAGE_TOPICS:
                continue
            exact: list[Any] = []
            floats: list[float] = []
            fields: list[str] = []
            _flatten(decoded, "", t0, exact, floats, fields)
            topic = out.setdefault(channel.topic, TopicValues(fields, [], [], []))
            topic.log_ns.append(message.log_time - t0)
            topic.exact.append(exact)
            topic.floats.append(floats)
    return out


def save_reference(path: Path, values: dict[str, TopicValues], **about: Any) -> None:
    """Write a reference file (gzipped JSON; floats as Python's repr, which reads back to the same double)."""
    doc = {"format": FORMAT, **about, "topics": {name: vars(topic) for name, topic in sorted(values.items())}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(json.dumps(doc, separators=(",", ":")).encode(), mtime=0))


def load_reference(path: Path) -> tuple[dict[str, Any], dict[str, TopicValues]]:
    """A reference file's `about` entries and its topics."""
    doc = json.loads(gzip.decompress(path.read_bytes()))
    if doc.pop("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT!r} file")
    topics = {name: TopicValues(**topic) for name, topic in doc.pop("topics").items()}
    return doc, topics


def first_difference(got: dict[str, TopicValues], ref: dict[str, TopicValues], tol: float = FLOAT_TOL) -> str | None:
    """None where `got` records what `ref` does within `tol`; else the first difference, in words: the topic, the
    message and field, and by how much."""
    if set(got) != set(ref):
        return f"topics differ: only recorded now {sorted(set(got) - set(ref))}, only in the reference " + str(
            sorted(set(ref) - set(got))
        )
    for name in sorted(ref):
        a, b = got[name], ref[name]
        if len(a.log_ns) != len(b.log_ns):
            return f"{name}: {len(a.log_ns)} messages, the reference has {len(b.log_ns)}"
        if a.fields != b.fields:
            return f"{name}: float fields {a.fields}, the reference has {b.fields}"
        for i, (ta, tb) in enumerate(zip(a.log_ns, b.log_ns, strict=True)):
            where = f"{name} message {i} (log time {tb / 1e9:.3f} s)"
            if ta != tb:
                return f"{where}: log time {ta} ns, the reference has {tb} ns"
            if a.exact[i] != b.exact[i]:
                k = next((k for k, (x, y) in enumerate(zip(a.exact[i], b.exact[i], strict=False)) if x != y), None)
                if k is None:
                    return f"{where}: {len(a.exact[i])} exact values, the reference has {len(b.exact[i])}"
                return f"{where}: exact value {k} is {a.exact[i][k]!r}, the reference has {b.exact[i][k]!r}"
            if len(a.floats[i]) != len(b.floats[i]):
                return f"{where}: {len(a.floats[i])} floats, the reference has {len(b.floats[i])}"
            for field, x, y in zip(a.fields, a.floats[i], b.floats[i], strict=True):
                if not (abs(x - y) <= tol or (math.isnan(x) and math.isnan(y))):
                    return f"{where} {field}: {x!r}, the reference has {y!r} (differs by {abs(x - y):.3g} > {tol:g})"
    return None
