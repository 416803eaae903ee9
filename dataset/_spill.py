"""Images held on disk while a slice runs, so its memory stays flat however long the inputs are.

The slicer reads every input before it writes a shard (the demo clock and the split need all of them), but it
needs an image's bytes only twice: when it is read and when its row is written. A `Spill` is one unlinked
temporary file the images are appended to as they are read; a `JpegColumn` is one topic's images on it (offsets
and lengths in arrays), read back with `os.pread` (the page cache holds them, not the process). The file has no
name on disk, so a killed slice leaves nothing behind.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import overload

import numpy as np
import numpy.typing as npt

I64 = npt.NDArray[np.int64]


class Spill:
    """An append-only temporary file of byte strings.

    Args:
        near: a path the file should live beside (its nearest existing directory holds it: the shards' disk,
            not a RAM-backed /tmp); None: the system's temporary directory.
    """

    def __init__(self, near: Path | None = None) -> None:
        where = None
        if near is not None:
            where = next((p for p in (near, *near.parents) if p.is_dir()), None)
        self._file = tempfile.TemporaryFile(dir=where)  # noqa: SIM115 (closed by close(), or with the spill)
        self._fd = self._file.fileno()
        self._end = 0

    def append(self, data: bytes) -> tuple[int, int]:
        """Writes `data` at the end; returns its (offset, length) [bytes]."""
        offset = self._end
        os.pwrite(self._fd, data, offset)
        self._end += len(data)
        return offset, len(data)

    def read(self, offset: int, length: int) -> bytes:
        """The `length` bytes at `offset`."""
        return os.pread(self._fd, length, offset)

    @property
    def size(self) -> int:
        """Bytes written so far."""
        return self._end

    def close(self) -> None:
        """Deletes the file (it has no name: closing it frees its space)."""
        self._file.close()

    def __enter__(self) -> Spill:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class JpegColumn(Sequence[bytes | None]):
    """A topic's images on a `Spill`, in stamp order: item i is its bytes, or None for a bad image.

    Args:
        spill: the file they are on.
        offsets: per image, where it starts [bytes].
        lengths: per image, its length [bytes]; -1 for a bad image (None).
    """

    def __init__(self, spill: Spill, offsets: I64, lengths: I64) -> None:
        self._spill = spill
        self.offsets = np.asarray(offsets, dtype=np.int64)
        self.lengths = np.asarray(lengths, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.offsets)

    @overload
    def __getitem__(self, index: int) -> bytes | None: ...

    @overload
    def __getitem__(self, index: slice) -> list[bytes | None]: ...

    def __getitem__(self, index: int | slice) -> bytes | list[bytes | None] | None:
        if isinstance(index, slice):
            return [self[k] for k in range(*index.indices(len(self)))]
        n = int(self.lengths[index])
        return None if n < 0 else self._spill.read(int(self.offsets[index]), n)

    def __iter__(self) -> Iterator[bytes | None]:
        return (self[k] for k in range(len(self)))

    @property
    def missing(self) -> npt.NDArray[np.bool_]:
        """Per image, whether it is bad (None), without reading any."""
        return self.lengths < 0


def missing(images: Sequence[bytes | None]) -> npt.NDArray[np.bool_]:
    """Per image of a list or a `JpegColumn`, whether it is None (a bad image)."""
    if isinstance(images, JpegColumn):
        return images.missing
    return np.array([im is None for im in images], dtype=bool)


def byte_lengths(images: Sequence[bytes | None]) -> I64:
    """Per image of a list or a `JpegColumn`, its length [bytes] (0 for None), without reading any."""
    if isinstance(images, JpegColumn):
        return np.maximum(images.lengths, 0)
    return np.array([0 if im is None else len(im) for im in images], dtype=np.int64)
