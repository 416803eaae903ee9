"""A tolerant, sequential MCAP record scanner: reads any valid layout and stops cleanly where a file breaks.

The mcap library's indexed reader needs a well-formed summary; its stream reader raises on a truncated
tail. `info` and `recover` need neither: they walk the records from the start, open chunks themselves,
and report the byte offset and reason where the data stops making sense.
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
)

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
# Records a scan yields; index and summary records carry nothing the data section does not.
_PARSERS: dict[int, type[McapRecord]] = {
    Opcode.HEADER: Header,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.MESSAGE: Message,
    Opcode.CHUNK: Chunk,
    Opcode.METADATA: Metadata,
    Opcode.ATTACHMENT: Attachment,
    Opcode.DATA_END: DataEnd,
    Opcode.FOOTER: Footer,
}


@dataclass
class ScanState:
    """Where a scan got to.

    Attributes:
        complete: the footer and closing magic were read.
        broke_at: byte offset of the first record that could not be read (None if none).
        reason: why it could not be read.
        chunks: number of chunks opened.
        compression: chunk compressions seen.
    """

    complete: bool = False
    broke_at: int | None = None
    reason: str | None = None
    chunks: int = 0
    compression: frozenset[str] = frozenset()


class _Broken(ValueError):
    """The data stops making sense at byte `offset`."""

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset


def _decompress(chunk: Chunk) -> bytes:
    """The chunk's records, every frame of them.

    A compressed stream may hold several frames back to back (both formats allow it, and the reference readers
    decode them all); the libraries' one-shot calls stop after the first.
    """
    if chunk.compression == "zstd":
        import zstandard

        if chunk.uncompressed_size:  # the common case, one frame: the fast one-shot call
            out = zstandard.decompress(chunk.data, chunk.uncompressed_size)
            if len(out) == chunk.uncompressed_size:
                return bytes(out)
        # Several frames, or an empty chunk from a streaming encoder (its frame header has no content size).
        # Read in pieces and stop past the stated size: that is enough to tell it is wrong, and a corrupt size
        # never becomes one huge allocation.
        reader = zstandard.ZstdDecompressor().stream_reader(bytes(chunk.data), read_across_frames=True)
        parts, size = [], 0
        while size <= chunk.uncompressed_size and (part := reader.read(1 << 20)):
            parts.append(part)
            size += len(part)
        return b"".join(parts)
    if chunk.compression == "lz4":
        import lz4.frame

        parts, rest = [], bytes(chunk.data)
        while rest:
            frame = lz4.frame.LZ4FrameDecompressor()
            parts.append(frame.decompress(rest))
            if not frame.eof:
                raise ValueError("truncated lz4 frame")
            rest = frame.unused_data
        return b"".join(parts)
    if chunk.compression == "":
        return bytes(chunk.data)
    raise ValueError(f"unsupported chunk compression {chunk.compression!r}")


def _parse(opcode: int, content: bytes) -> McapRecord | None:
    cls = _PARSERS.get(opcode)
    if cls is None:
        return None
    stream = ReadDataStream(BytesIO(content))
    if cls is Message:
        return Message.read(stream, len(content))
    return cls.read(stream)  # type: ignore[attr-defined]


def _records(data: bytes | memoryview | mmap.mmap, base: int) -> Iterator[tuple[int, int, bytes]]:
    """(offset, opcode, content) of each whole record in `data`; raises _Broken at a broken one."""
    pos, end = 0, len(data)
    while pos < end:
        if end - pos < _RECORD_HEAD.size:
            raise _Broken(base + pos, f"truncated record header at byte {base + pos}")
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        if length > end - pos - _RECORD_HEAD.size:
            raise _Broken(
                base + pos,
                f"truncated record (opcode 0x{opcode:02x}) at byte {base + pos}: needs {length} bytes, "
                f"{end - pos - _RECORD_HEAD.size} left",
            )
        start = pos + _RECORD_HEAD.size
        yield base + pos, opcode, bytes(data[start : start + length])
        pos = start + length


def scan(path: str | Path, state: ScanState) -> Iterator[McapRecord]:
    """Yields the data records of an MCAP file in file order, chunks opened, until the end or a break.

    Args:
        path: the file.
        state: filled in as the scan goes (read it after iterating).

    Raises:
        OSError: the file cannot be opened.
    """
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        # A memory map lets multi-GB recordings be walked without reading them into memory first.
        data: bytes | mmap.mmap = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
    yield from _scan_bytes(data, state)


def _scan_bytes(data: bytes | mmap.mmap, state: ScanState) -> Iterator[McapRecord]:
    if data[: len(MAGIC)] != MAGIC:
        state.broke_at, state.reason = 0, "not an MCAP file (bad magic)" if data else "empty file"
        return
    compressions: set[str] = set()
    try:
        for offset, opcode, content in _records(memoryview(data)[len(MAGIC) :], len(MAGIC)):
            try:
                record = _parse(opcode, content)
            except Exception as err:  # any parse failure means the record is corrupt
                raise _Broken(offset, f"corrupt record (opcode 0x{opcode:02x}) at byte {offset}: {err}") from None
            if isinstance(record, Chunk):
                try:
                    inner = _decompress(record)
                except Exception as err:  # lz4 and zstd raise their own types
                    raise _Broken(offset, f"chunk at byte {offset} does not decompress: {err}") from None
                if len(inner) != record.uncompressed_size:  # records lost (or invented) on the way
                    raise _Broken(
                        offset,
                        f"chunk at byte {offset} decompresses to {len(inner)} bytes, not the "
                        f"{record.uncompressed_size} its header says",
                    )
                if record.uncompressed_crc and zlib.crc32(inner) != record.uncompressed_crc:
                    raise _Broken(offset, f"chunk at byte {offset} fails its CRC")
                state.chunks += 1
                compressions.add(record.compression or "none")
                try:
                    inner_records = list(_records(inner, 0))
                    parsed = [_parse(op, c) for _, op, c in inner_records]
                except Exception as err:  # a chunk is kept whole or not at all
                    raise _Broken(offset, f"chunk at byte {offset} holds a corrupt record: {err}") from None
                for inner_record in parsed:
                    if inner_record is not None:
                        yield inner_record
            elif isinstance(record, Footer):
                end = offset + _RECORD_HEAD.size + len(content)
                if data[end : end + len(MAGIC)] != MAGIC:
                    raise _Broken(offset, f"footer at byte {offset} is not followed by the closing magic")
                state.complete = True
                return
            elif record is not None:
                yield record
        raise _Broken(len(data), f"file ends at byte {len(data)} without a footer")
    except _Broken as err:
        state.broke_at, state.reason = err.offset, str(err)
    finally:
        state.compression = frozenset(compressions)
