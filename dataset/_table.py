"""A shard's rows, built a range at a time: the writer asks for each part's rows in chunks, so a shard's images
are read from the spill as they are written, never all held at once."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from ._inputs import InputData
from ._sensor_columns import (
    GRIPPER_COLUMN,
    OPENING_COLUMN,
    WRENCH_COLUMNS,
    ShardSensors,
    image_column,
    stamp_column,
)
from ._spill import byte_lengths
from ._write import POSE_COLUMNS, SCHEMA, TWIST_COLUMNS

I64 = npt.NDArray[np.int64]
ORIGIN_DEMO, ORIGIN_CORRECTION = "demo", "correction"


class ShardRows:
    """The rows of one shard: every column but the images held (small), the images read per range.

    Args:
        inputs: the slice's inputs.
        source: per row, its input.
        index: per row, its wrist image's index within the input.
        values: per row, its other columns: `demo_clock_ns`, `demo_index`, `split`, `origin`, `twist` (N x 6),
            `pose` (N x 7), and per sensor key (`ShardSensors.keys`) the sample index in its input.
        sensors: the shard's sensors, None where it has none (today's columns only).
    """

    def __init__(
        self,
        inputs: Sequence[InputData],
        source: I64,
        index: I64,
        values: dict[str, Any],
        sensors: ShardSensors | None,
    ) -> None:
        self.inputs, self.source, self.index, self.sensors = inputs, source, index, sensors
        self.values = values
        self.schema = SCHEMA if sensors is None else pa.schema([*SCHEMA, *sensors.fields()])
        self._series = self._sensor_values() if sensors is not None else {}

    @property
    def num_rows(self) -> int:
        return len(self.source)

    def _per_row(self, get: Any, dtype: Any, width: int | None = None) -> npt.NDArray[Any]:
        """A per-input array gathered per row: get(input, rows of that input) for each input."""
        shape = (self.num_rows,) if width is None else (self.num_rows, width)
        out = np.zeros(shape, dtype=dtype)
        for s, d in enumerate(self.inputs):
            mine = self.source == s
            if mine.any():
                out[mine] = get(d, np.flatnonzero(mine))
        return out

    def _sensor_values(self) -> dict[str, npt.NDArray[Any]]:
        """The sensor columns but the images: camera stamps, wrench, gripper, opening."""
        assert self.sensors is not None
        v, out = self.values, {}
        for c in self.sensors.cameras:
            key = f"camera:{c}"
            out[stamp_column(c)] = self._per_row(
                lambda d, r, c=c, k=key: d.sensors.cameras[c].stamps[v[k][r]], np.int64
            )
        if self.sensors.wrench:
            out["wrench"] = self._per_row(lambda d, r: d.sensors.wrench.values[v["wrench"][r]], np.float64, 6)
        for key, name in (("gripper", GRIPPER_COLUMN), ("opening", OPENING_COLUMN)):
            if key in v:
                out[name] = self._per_row(lambda d, r, k=key: getattr(d.sensors, k).values[v[k][r], 0], np.float64)
        return out

    def _images(self, column: str) -> list[Sequence[bytes | None]]:
        """Per input, the images of a column (`image` or `image_NAME`)."""
        if column == "image":
            return [d.images for d in self.inputs]
        camera = column[len("image_") :]
        return [d.sensors.cameras[camera].images if d.sensors else [] for d in self.inputs]

    def _image_rows(self, column: str) -> I64:
        """Per row, the index of its image in its input's `column` images."""
        if column == "image":
            return self.index
        return np.asarray(self.values[f"camera:{column[len('image_') :]}"], dtype=np.int64)

    def image_columns(self) -> list[str]:
        """The columns of JPEG bytes."""
        return ["image", *(image_column(c) for c in (self.sensors.cameras if self.sensors else ()))]

    def byte_sizes(self) -> I64:
        """Per row, the bytes of its images (what a part's size is counted in)."""
        total = np.zeros(self.num_rows, dtype=np.int64)
        for column in self.image_columns():
            images, rows = self._images(column), self._image_rows(column)
            for s, d in enumerate(images):
                mine = self.source == s
                total[mine] += byte_lengths(d)[rows[mine]] if len(d) else 0
        return total

    def image(self, column: str, row: int) -> bytes | None:
        """The bytes of one row's image in `column`."""
        s = int(self.source[row])
        return self._images(column)[s][int(self._image_rows(column)[row])]

    def table(self, a: int, b: int, images: bool = True) -> pa.Table:
        """Rows [a, b) as a table of the shard's schema (without the image columns unless `images`)."""
        src, idx, v = self.source[a:b], self.index[a:b], self.values
        columns: dict[str, Any] = {
            "stamp_ns": [int(self.inputs[s].image_stamps[j]) for s, j in zip(src, idx, strict=True)],
            "demo_clock_ns": v["demo_clock_ns"][a:b],
            "session_id": [self.inputs[s].session_id for s in src],
            "demo_index": v["demo_index"][a:b].astype(np.int32),
            "split": v["split"][a:b],
            "origin": v["origin"][a:b],
        }
        if images:
            columns["image"] = [self.image("image", r) for r in range(a, b)]
        for c, name in enumerate(TWIST_COLUMNS):
            columns[name] = v["twist"][a:b, c].astype(np.float32)
        for c, name in enumerate(POSE_COLUMNS):
            columns[f"pose_{name}"] = v["pose"][a:b, c].astype(np.float32)
        for camera in self.sensors.cameras if self.sensors else ():
            if images:
                columns[image_column(camera)] = [self.image(image_column(camera), r) for r in range(a, b)]
            columns[stamp_column(camera)] = self._series[stamp_column(camera)][a:b]
        if "wrench" in self._series:
            for k, name in enumerate(WRENCH_COLUMNS):
                columns[name] = self._series["wrench"][a:b, k].astype(np.float32)
        for name in (GRIPPER_COLUMN, OPENING_COLUMN):
            if name in self._series:
                columns[name] = self._series[name][a:b].astype(np.float32)
        schema = self.schema if images else pa.schema([f for f in self.schema if f.name in columns])
        return pa.table(columns, schema=schema)

    def wrench(self, rows: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64]:
        """The wrench of the rows selected [N, N m], as float32 values (what the shard stores)."""
        return self._series["wrench"][rows].astype(np.float32).astype(np.float64)
