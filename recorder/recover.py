"""`demotape recover`: salvage every complete message of a truncated or crashed MCAP into a valid file."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from typing import NamedTuple

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from demotape._io import write_text_atomic

from ._scan import ScanState, scan
from .edits import sidecar_path
from .errors import RecorderError
from .writer import PART_SUFFIX


class RecoverReport(NamedTuple):
    """What `recover` kept and where the source broke.

    Attributes:
        output: the file written.
        messages: messages kept.
        per_topic: messages kept per topic.
        dropped: messages skipped because their channel was never defined.
        source_complete: the source was already a complete file (recover then re-indexes it).
        broke_at: byte offset in the source where reading stopped (None if complete).
        reason: why reading stopped there.
        edits: the output's edits sidecar (the source's, carried over), None when the source has none.
    """

    output: Path
    messages: int
    per_topic: dict[str, int]
    dropped: int
    source_complete: bool
    broke_at: int | None
    reason: str | None
    edits: Path | None = None


def default_output(src: Path) -> Path:
    """`x.mcap.part` -> `x.mcap`; `x.mcap` -> `x.recovered.mcap`."""
    name = src.name
    if name.endswith(".mcap" + PART_SUFFIX):
        return src.with_name(name[: -len(PART_SUFFIX)])
    stem = name[: -len(".mcap")] if name.endswith(".mcap") else name
    return src.with_name(stem + ".recovered.mcap")


def recover(src: str | Path, dst: str | Path, force: bool = False) -> RecoverReport:
    """Copies every readable record of `src` into a new, fully indexed MCAP at `dst`.

    Schemas, channels (with their metadata), messages (log time, publish time, sequence), metadata
    records and attachments are kept in file order; the first unreadable byte ends the copy. The source's
    demo edits (its `.edits.json` sidecar) go with it: `x.mcap.part` and `x.mcap` share one; any other output
    name gets a copy of it.

    Raises:
        RecorderError: `src` is missing or not MCAP at all, or `dst` (or its sidecar) exists (without `force`).
    """
    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise RecorderError(f"no such file: {src}")
    if src.resolve() == dst.resolve():
        raise RecorderError(f"output {dst} is the input; choose another name")
    if dst.exists() and not force:
        raise RecorderError(f"{dst} exists; pass --force to overwrite it")
    edits_src, edits_dst = sidecar_path(src), sidecar_path(dst)
    carry = edits_src.is_file() and edits_src.resolve() != edits_dst.resolve()
    if carry and edits_dst.exists() and not force:
        raise RecorderError(f"{edits_dst} exists; pass --force to overwrite it with {edits_src.name}")
    tmp = dst.with_name(dst.name + ".recovering")
    state = ScanState()
    try:
        with open(tmp, "wb") as f:
            kept, per_topic, dropped = _copy(src, f, state)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if kept is None:
        tmp.unlink(missing_ok=True)
        raise RecorderError(f"{src} is not a recoverable MCAP file: {state.reason}")
    os.replace(tmp, dst)
    if carry:
        write_text_atomic(edits_dst, edits_src.read_text())
    edits = edits_dst if edits_dst.is_file() else None
    return RecoverReport(dst, kept, per_topic, dropped, state.complete, state.broke_at, state.reason, edits)


def _copy(src: Path, out: object, state: ScanState) -> tuple[int | None, dict[str, int], int]:
    writer: Writer | None = None
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    topics: dict[int, str] = {}
    per_topic: Counter[str] = Counter()
    kept = dropped = 0
    for rec in scan(src, state):
        if isinstance(rec, Header):
            if writer is None:  # a repeated header would restart the output mid-file
                writer = Writer(out, compression=CompressionType.ZSTD)  # type: ignore[arg-type]
                writer.start(profile=rec.profile, library=rec.library)
            continue
        if writer is None:
            # Every valid MCAP opens with a header; without one nothing after it can be trusted.
            break
        if isinstance(rec, Schema):
            if rec.id not in schema_ids:
                schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel):
            if rec.id not in channel_ids:
                schema = schema_ids.get(rec.schema_id, 0)
                channel_ids[rec.id] = writer.register_channel(rec.topic, rec.message_encoding, schema, rec.metadata)
                topics[rec.id] = rec.topic
        elif isinstance(rec, Message):
            cid = channel_ids.get(rec.channel_id)
            if cid is None:
                dropped += 1
                continue
            writer.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
            per_topic[topics[rec.channel_id]] += 1
            kept += 1
        elif isinstance(rec, Metadata):
            writer.add_metadata(rec.name, rec.metadata)
        elif isinstance(rec, Attachment):
            writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
    if writer is None:
        return None, {}, 0
    writer.finish()
    return kept, dict(per_topic), dropped
