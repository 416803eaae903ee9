"""Fuzzes the MCAP ingest path: every mutated input reads, or fails with demotape's own error, in bounded time and
memory.

Targets: the record scanner (recorder/_scan.py), `McapStream`, `inspect_mcap`, `recover` (whose output must then
read back whole) and the slicer's input reader (dataset/_inputs.py). Inputs are mutations of valid seeds built at
start: a tiny sim session as recorded, the same session rewritten unchunked and in uncompressed chunks without
CRCs (so mutations reach the records a CRC would otherwise guard), and small mcap-writer files (zstd, lz4).
Mutations flip, set, insert and delete bytes, truncate, patch record lengths and opcodes, set integers to edge
values (2^63, 2^64 - 1, ...) and duplicate records. Hypothesis draws them and shrinks each finding to the fewest,
simplest mutations; whole records, then byte runs, are then deleted while it still fails the same way, and the
result is saved with its traceback under --out.

The invariant, per input and target: it returns, or raises RecorderError (DatasetError for the slicer's reader)
with a one-line message; never another exception, never past --timeout seconds, never growing the peak RSS by
more than a quarter of --memory-mb (the address space is capped at --memory-mb more than at start, so a runaway
allocation fails instead of taking the machine). --seed fixes the mutations; the sim session seed differs run to
run in its id and timestamps only.

    python tools/fuzz_mcap.py [--seconds 120] [--seed 0] [--out fuzz-findings] [--timeout 5] [--memory-mb 2048]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import signal
import struct
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any, NamedTuple

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st
from hypothesis.errors import Flaky

from demotape.dataset import DatasetError
from demotape.dataset._inputs import read_input
from demotape.recorder import McapStream, RecorderError
from demotape.recorder._scan import ScanState, scan
from demotape.recorder.info import inspect_mcap
from demotape.recorder.recover import recover

ROOT = Path(__file__).resolve().parent.parent
ROOMS = tuple(str(ROOT / room) for room in ("demotape", "robot", "recorder", "dataset", "trainer", "player"))
OPS = ("flip", "byte", "insert", "delete", "truncate", "length", "opcode", "int", "duplicate")
# Values that sit on a boundary of some field: lengths, counts, ids, u32 and u64 limits, the int64 sign bit.
EDGES: tuple[int, ...] = (0, 1, 2, 7, 8, 9, 0x7F, 0x80, 0xFF, 0x7FFF_FFFF, 0x8000_0000, 0xFFFF_FFFF)
EDGES += (1 << 32, 1 << 62, 1 << 63, (1 << 64) - 1)
ROUND = 200  # examples per Hypothesis run; the time budget is checked between runs


class Finding(NamedTuple):
    """An input on which a target broke the invariant."""

    signature: tuple[str, str, str]  # target, exception type, the innermost demotape frame (file:line)
    message: str
    data: bytes
    trace: str


@dataclass
class Stats:
    """What a fuzzing run did."""

    iterations: int = 0
    seconds: float = 0.0
    findings: list[Finding] = field(default_factory=list)

    @property
    def rate(self) -> float:
        """Inputs per second."""
        return self.iterations / self.seconds if self.seconds > 0 else 0.0


class _Timeout(BaseException):
    """An input ran past the per-input limit (a BaseException: no `except Exception` swallows it)."""


class _Found(Exception):
    def __init__(self, finding: Finding) -> None:
        super().__init__(finding.message)
        self.finding = finding


# Seeds ------------------------------------------------------------------------------------------------------


def _rewrite(src: Path, dst: Path, **writer: Any) -> Path:
    """`src` rewritten by the mcap writer with other layout options (chunking, compression, CRCs)."""
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.writer import Writer

    with open(dst, "wb") as f:
        w = Writer(f, **writer)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for rec in scan(src, ScanState()):
            if isinstance(rec, Header):
                w.start(rec.profile, rec.library)
            elif isinstance(rec, Schema):
                schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                channels[rec.id] = w.register_channel(rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0))
            elif isinstance(rec, Message):
                w.add_message(channels[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, rec.metadata)
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        w.finish()
    return dst


def _writer_file(path: Path, compression: Any) -> Path:
    """A small ROS 2 file from the mcap writer: images, twists, a pose, the button, metadata and an attachment."""
    import cv2
    import numpy as np
    from mcap.writer import Writer

    from demotape.recorder import ros2
    from demotape.robot import Pose, Twist

    with open(path, "wb") as f:
        w = Writer(f, compression=compression, chunk_size=2048)
        w.start("ros2", "fuzz seed")
        w.add_metadata("demotape.session", {"session_id": "f" * 32, "format_version": "1"})
        w.add_attachment(1, 1, "world.xml", "application/xml", b"<mujoco/>")
        ids = {}
        for topic, msgtype in (
            ("/camera/image/compressed", "sensor_msgs/msg/CompressedImage"),
            ("/teleop/twist", "geometry_msgs/msg/TwistStamped"),
            ("/robot/ee_pose", "geometry_msgs/msg/PoseStamped"),
            ("/teleop/recording", "std_msgs/msg/Bool"),
        ):
            ids[topic] = w.register_channel(
                topic, "cdr", w.register_schema(msgtype, "ros2msg", ros2.schema_text(msgtype))
            )
        for k in range(6):
            s = 10**12 + k * 33_333_333
            jpeg = cv2.imencode(".jpg", np.full((8, 8, 3), 40 * k, np.uint8))[1].tobytes()
            w.add_message(ids["/camera/image/compressed"], s, ros2.compressed_image(s, "cam", jpeg), s)
            w.add_message(ids["/teleop/twist"], s, ros2.twist_stamped(s, "tool0", Twist(0.01 * k)), s)
            w.add_message(ids["/robot/ee_pose"], s, ros2.pose_stamped(s, "base", Pose(0.1, 0, 0.3, 0, 0, 0, 1)), s)
            if k % 3 == 0:
                w.add_message(ids["/teleop/recording"], s, ros2.bool_msg(k == 0), s)
        w.finish()
    return path


def build_seeds(workdir: Path) -> dict[str, bytes]:
    """The valid files mutations start from, by name."""
    from mcap.writer import CompressionType

    from demotape.recorder import RecordConfig, record_session

    session = record_session(RecordConfig(out_dir=workdir / "rec", minutes=0.02, camera_size=16)).path
    paths = {
        "session": session,
        "session-flat": _rewrite(session, workdir / "flat.mcap", use_chunking=False),
        "session-nocrc": _rewrite(
            session, workdir / "nocrc.mcap", compression=CompressionType.NONE, enable_crcs=False, chunk_size=4096
        ),
        "writer-zstd": _writer_file(workdir / "zstd.mcap", CompressionType.ZSTD),
        "writer-lz4": _writer_file(workdir / "lz4.mcap", CompressionType.LZ4),
    }
    return {name: path.read_bytes() for name, path in paths.items()}


def record_offsets(data: bytes, inner: bool = True) -> list[int]:
    """Byte offsets of the records (top level and, with `inner`, inside uncompressed chunks), up to where the
    file stops parsing."""
    offsets, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        offsets.append(pos)
        # A chunk: 3 u64, a u32 crc, the compression name (u32 length), the records (u64 length).
        name_at = pos + 9 + 28
        if inner and opcode == 0x06 and name_at + 12 <= len(data) and data[name_at : name_at + 4] == bytes(4):
            first, records = name_at + 12, struct.unpack_from("<Q", data, name_at + 4)[0]
            at = first
            while at + 9 <= min(first + records, len(data)):  # uncompressed: its records lie in the file as they are
                offsets.append(at)
                at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
        pos += 9 + length
    return offsets


def without_record(data: bytes, at: int) -> bytes | None:
    """`data` less the record at offset `at`; a record inside an uncompressed chunk leaves the chunk's lengths
    fixed up and its CRC off. None if no whole record starts there."""
    if at + 9 > len(data):
        return None
    end = at + 9 + struct.unpack_from("<Q", data, at + 1)[0]
    if end > len(data):
        return None
    out = bytearray(data[:at] + data[end:])
    chunk = max((o for o in record_offsets(data, inner=False) if o < at), default=None)
    if chunk is None or data[chunk] != 0x06 or data[chunk + 37 : chunk + 41] != bytes(4):
        return bytes(out)
    if chunk + 49 <= at < chunk + 9 + struct.unpack_from("<Q", data, chunk + 1)[0]:  # in its records
        for pos in (chunk + 1, chunk + 25, chunk + 41):  # the chunk's length, uncompressed size, records length
            struct.pack_into("<Q", out, pos, struct.unpack_from("<Q", out, pos)[0] - (end - at))
        struct.pack_into("<I", out, chunk + 33, 0)  # no CRC: the scanner skips the check
    return bytes(out)


# Mutation ---------------------------------------------------------------------------------------------------


def mutate(data: bytes, offsets: list[int], ops: list[tuple[str, int, int, int]]) -> bytes:
    """Applies (op, position, argument, edge value index) mutations in order."""
    out = bytearray(data)
    for op, pos, arg, edge in ops:
        n = len(out)
        at = (offsets[pos % len(offsets)] if offsets and op in ("length", "opcode", "duplicate") else pos) % max(n, 1)
        value = EDGES[edge % len(EDGES)]
        if op == "truncate":
            del out[pos % (n + 1) :]
        elif n == 0:
            out += arg.to_bytes(4, "little")
        elif op == "flip":
            out[at] ^= 1 << (arg % 8)
        elif op == "byte":
            out[at] = arg % 256
        elif op == "insert":
            out[at:at] = arg.to_bytes(4, "little")[: 1 + arg % 4]
        elif op == "delete":
            del out[at : at + 1 + arg % 64]
        elif op == "length" and at + 9 <= n:
            old = struct.unpack_from("<Q", out, at + 1)[0]
            new = value if arg % 2 else max(old + (arg >> 1) % 33 - 16, 0)
            out[at + 1 : at + 9] = struct.pack("<Q", new % (1 << 64))
        elif op == "opcode":
            out[at] = arg % 0x12 if arg % 4 else (0x80, 0xFF, 0x00)[arg % 3]
        elif op == "int":
            width = 8 if arg % 2 else 4
            if offsets and arg % 3 == 0:  # into a record's first fields: ids, times, sizes, string lengths
                at = (offsets[pos % len(offsets)] + 9 + (arg >> 2) % 40) % n
            out[at : at + width] = (value % (1 << (8 * width))).to_bytes(width, "little")
        elif op == "duplicate" and at + 9 <= n:
            length = struct.unpack_from("<Q", out, at + 1)[0]
            record = bytes(out[at : at + 9 + min(length, n)])
            where = offsets[arg % len(offsets)] % (n + 1)
            out[where:where] = record
    return bytes(out)


def strategy(names: list[str]) -> st.SearchStrategy[tuple[str, list[tuple[str, int, int, int]]]]:
    """(seed name, mutations) cases; Hypothesis shrinks toward fewer mutations, small positions and values."""
    op = st.tuples(
        st.sampled_from(OPS), st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1), st.integers(0, len(EDGES) - 1)
    )
    return st.tuples(st.sampled_from(names), st.lists(op, min_size=1, max_size=4))


# Targets and the invariant ----------------------------------------------------------------------------------


def _check_recover(path: Path, dst: Path) -> None:
    dst.unlink(missing_ok=True)
    report = recover(path, dst, force=True)
    state = ScanState()
    kept = sum(1 for rec in scan(dst, state) if type(rec).__name__ == "Message")
    if not state.complete or kept != report.messages:
        raise AssertionError(f"recover wrote {kept} messages (complete {state.complete}), reported {report.messages}")
    leftovers = sorted(p.name for p in dst.parent.iterdir() if p != dst and p.name != path.name)
    if leftovers:
        raise AssertionError(f"recover left {leftovers} beside its output")


def targets(path: Path, dst: Path) -> list[tuple[str, Callable[[], object], tuple[type[BaseException], ...]]]:
    """(name, call, the errors it may raise) of each ingest entry point, on the input at `path`."""
    return [
        ("scan", lambda: list(scan(path, ScanState())), ()),
        ("stream", lambda: list(McapStream(path)), (RecorderError,)),
        ("info", lambda: json.dumps(inspect_mcap(path)), (RecorderError,)),
        ("recover", lambda: _check_recover(path, dst), (RecorderError,)),
        ("slice-input", lambda: read_input(path), (DatasetError,)),
    ]


def _where(tb: Any) -> str:
    """The innermost frame in demotape's code (else the innermost of all), as file:line."""
    frames = traceback.extract_tb(tb)
    frame = ([f for f in frames if f.filename.startswith(ROOMS)] or frames)[-1]
    name = Path(frame.filename)
    return f"{name.relative_to(ROOT) if name.is_relative_to(ROOT) else name}:{frame.lineno}"


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    raise _Timeout


def check(data: bytes, workdir: Path, timeout_s: float, memory_mb: float, only: str | None = None) -> list[Finding]:
    """Runs every target (or only one) on `data`; returns a Finding for each that broke the invariant."""
    path, dst = workdir / "input.mcap", workdir / "recovered.mcap"
    path.write_bytes(data)
    found = []
    for name, call, allowed in targets(path, dst):
        if only is not None and name != only:
            continue
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
        try:
            call()
        except allowed as err:
            if "\n" in str(err):
                found.append(Finding((name, "multi-line message", _where(err.__traceback__)), repr(str(err)), data, ""))
        except (_Timeout, Exception) as err:
            kind = f"timeout > {timeout_s:g} s" if isinstance(err, _Timeout) else type(err).__name__
            trace = "".join(traceback.format_exception(err))
            found.append(Finding((name, kind, _where(err.__traceback__)), str(err).split("\n")[0][:300], data, trace))
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - rss
        if grown > memory_mb / 4:
            found.append(Finding((name, "memory", "peak RSS"), f"peak RSS grew {grown:.0f} MB", data, ""))
    for p in workdir.iterdir():  # whatever a target left, the next input starts clean
        if p.is_file() and p.name != path.name:
            p.unlink()
    return found


def minimize(finding: Finding, workdir: Path, timeout_s: float, memory_mb: float, budget_s: float) -> Finding:
    """Deletes whole records, then byte runs (halving their length), while the same target still fails the same
    way, for up to budget_s."""
    data, stop = finding.data, time.monotonic() + budget_s

    def same(candidate: bytes) -> Finding | None:
        found = check(candidate, workdir, timeout_s, memory_mb, only=finding.signature[0])
        return next((f for f in found if f.signature == finding.signature), None)

    k = len(record_offsets(data)) - 1
    while k >= 0 and time.monotonic() < stop:  # last to first: deleting one does not move those before it
        offsets = record_offsets(data)
        candidate = without_record(data, offsets[k]) if k < len(offsets) else None
        smaller = same(candidate) if candidate is not None else None
        if smaller is not None:
            finding, data = smaller, smaller.data
        k -= 1
    run = max(len(data) // 2, 1)
    while time.monotonic() < stop:
        i, shrunk = 0, False
        while i < len(data) and time.monotonic() < stop:
            smaller = same(data[:i] + data[i + run :])
            if smaller is not None:
                finding, data, shrunk = smaller, smaller.data, True
            else:
                i += run
        if run == 1 and not shrunk:
            break
        run = max(run // 2, 1) if not shrunk else run
    return finding


# The loop ---------------------------------------------------------------------------------------------------


def _limit_memory(memory_mb: float) -> None:
    """Caps the address space at the current size + memory_mb: a runaway allocation fails instead of swapping."""
    with open("/proc/self/status") as f:
        vm_kb = next(int(line.split()[1]) for line in f if line.startswith("VmSize:"))
    limit = int((vm_kb / 1024 + memory_mb) * 2**20)
    resource.setrlimit(resource.RLIMIT_AS, (limit, resource.getrlimit(resource.RLIMIT_AS)[1]))


def _save(finding: Finding, out: Path, k: int) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{k:03d}-{finding.signature[0]}-{finding.signature[1].split()[0]}"
    (out / f"{stem}.mcap").write_bytes(finding.data)
    (out / f"{stem}.txt").write_text(f"{finding.signature}\n{finding.message}\n\n{finding.trace}")
    return out / f"{stem}.mcap"


def fuzz(
    seeds: dict[str, bytes],
    seconds: float | None = None,
    iterations: int | None = None,
    seed: int = 0,
    out: Path | None = None,
    timeout_s: float = 5.0,
    memory_mb: float = 2048,
    minimize_s: float = 20.0,
    say: Callable[[str], None] = print,
) -> Stats:
    """Mutates the seeds until `seconds` or `iterations` run out; returns the counts and findings.

    Each finding is shrunk by Hypothesis (fewest, simplest mutations), then byte runs are deleted from it for up
    to `minimize_s`; with `out` it is saved there as NNN-TARGET-ERROR.mcap with a .txt of its traceback.
    """
    names = sorted(seeds)
    offsets = {name: record_offsets(data) for name, data in seeds.items()}
    stats, known = Stats(), set[tuple[str, str, str]]()
    start = time.monotonic()
    stop = start + seconds if seconds is not None else float("inf")
    hunting: list[tuple[str, str, str]] = []
    workdir = Path(tempfile.mkdtemp(prefix="fuzz-mcap-"))
    previous = signal.signal(signal.SIGALRM, _on_alarm)

    def prop(case: tuple[str, list[tuple[str, int, int, int]]]) -> None:
        name, ops = case
        data = mutate(seeds[name], offsets[name], ops)
        stats.iterations += 1
        for finding in check(data, workdir, timeout_s, memory_mb):
            if finding.signature in known:
                continue
            if not hunting:
                hunting.append(finding.signature)
            if finding.signature == hunting[0]:  # shrink one bug at a time; others are met again later
                raise _Found(finding)

    last_report, rnd = start, 0
    try:
        while time.monotonic() < stop and (iterations is None or stats.iterations < iterations):
            examples = ROUND if iterations is None else max(1, min(ROUND, iterations - stats.iterations))
            run = settings(
                max_examples=examples,
                database=None,
                deadline=None,
                phases=(Phase.generate, Phase.shrink),
                suppress_health_check=list(HealthCheck),
                report_multiple_bugs=False,
            )(hypothesis_seed(seed * 100_003 + rnd)(given(strategy(names))(prop)))
            hunting.clear()
            try:
                run()
            except _Found as found:
                small = minimize(found.finding, workdir, timeout_s, memory_mb, minimize_s)
                _record(small, stats, known, out, say)
            except Flaky as err:  # a finding that did not reproduce on replay (a timeout near the limit)
                say(f"flaky finding not kept: {str(err).splitlines()[0]}")
                known.update(hunting[:1])
            rnd += 1
            now = time.monotonic()
            if now - last_report >= 10:
                last_report = now
                say(
                    f"{now - start:6.0f} s  {stats.iterations} inputs  {stats.iterations / (now - start):.0f}/s  "
                    f"{len(stats.findings)} findings"
                )
    finally:
        signal.signal(signal.SIGALRM, previous)
        shutil.rmtree(workdir, ignore_errors=True)
        stats.seconds = time.monotonic() - start
    return stats


def _record(
    finding: Finding, stats: Stats, known: set[tuple[str, str, str]], out: Path | None, say: Callable[[str], None]
) -> None:
    known.add(finding.signature)
    stats.findings.append(finding)
    where = f" -> {_save(finding, out, len(stats.findings))}" if out is not None else ""
    what = " | ".join(finding.signature)
    say(f"FINDING {len(stats.findings)}: {what}: {finding.message} ({len(finding.data)} bytes){where}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=120.0, help="how long to fuzz (default: 120)")
    parser.add_argument("--seed", type=int, default=0, help="seeds Hypothesis: same seed, same inputs (default: 0)")
    parser.add_argument("--out", type=Path, default=Path("fuzz-findings"), help="reproducers go here")
    parser.add_argument("--timeout", type=float, default=5.0, help="limit per input and target [s] (default: 5)")
    parser.add_argument("--memory-mb", type=float, default=2048, help="allocation headroom [MiB] (default: 2048)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="fuzz-seeds-") as tmp:
        seeds = build_seeds(Path(tmp))
    for name, data in sorted(seeds.items()):
        print(f"seed {name}: {len(data)} bytes, {len(record_offsets(data))} records")
    _limit_memory(args.memory_mb)
    stats = fuzz(
        seeds, seconds=args.seconds, seed=args.seed, out=args.out, timeout_s=args.timeout, memory_mb=args.memory_mb
    )
    print(
        f"{stats.iterations} inputs in {stats.seconds:.0f} s ({stats.rate:.0f}/s), {len(stats.findings)} findings"
        + (f", reproducers in {args.out}" if stats.findings else "")
    )
    sys.exit(1 if stats.findings else 0)


if __name__ == "__main__":
    main()
