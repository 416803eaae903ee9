"""Shard columns an input brings beyond the defaults (its other cameras, wrench and gripper), on the slicer's
rule for sensors: a row takes each column's latest value at or before its own stamp.

An input that has them fills `InputData.sensor_columns` (column name -> `SensorColumn`) and `InputData.sensors`
(the manifest's `sensors` entry its columns make, docs/dataset.md); the slicer adds the columns after its own
and the entry to the manifest. Inputs without them leave both empty, and their shards are as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from .errors import DatasetError


class SensorColumn(NamedTuple):
    """One column's values at their stamps.

    Attributes:
        stamps: sorted stamps [ns, the input's clock].
        values: one per stamp: a list of bytes (a camera's JPEG frames) or a 1-D array.
        type: the column's Arrow type.
    """

    stamps: npt.NDArray[np.int64]
    values: Sequence[bytes | None] | npt.NDArray[Any]
    type: pa.DataType


def same_columns(inputs: Sequence[Any]) -> list[str]:
    """The sensor columns every input has (a shard's rows all have the same columns).

    Raises:
        DatasetError: inputs with different sensor columns, naming two of them.
    """
    names = list(inputs[0].sensor_columns) if inputs else []
    for d in inputs[1:]:
        if list(d.sensor_columns) != names:
            raise DatasetError(
                f"{d.path} has the sensor columns {list(d.sensor_columns) or 'none'}, {inputs[0].path} "
                f"{names or 'none'}: slice inputs with the same sensors together"
            )
    return names


def table_columns(inputs: Sequence[Any], source: npt.NDArray[np.int64], index: npt.NDArray[np.int64]) -> dict[str, Any]:
    """The sensor columns of the rows (input `source`, frame `index`), in the first input's column order.

    Raises:
        DatasetError: inputs that do not all have the same columns, or a row before a column's first value.
    """
    names = same_columns(inputs)
    out: dict[str, Any] = {}
    for name in names:
        picked: list[Any] = [None] * len(source)
        for s, d in enumerate(inputs):
            rows = np.flatnonzero(source == s)
            column = d.sensor_columns[name]
            k = np.searchsorted(column.stamps, d.image_stamps[index[rows]], side="right") - 1
            if (k < 0).any():
                raise DatasetError(f"{d.path}: {name} has no value at or before a frame's stamp")
            for r, i in zip(rows.tolist(), k.tolist(), strict=True):
                picked[r] = column.values[i]
        out[name] = pa.array(picked, inputs[0].sensor_columns[name].type)
    return out


def sensors_entry(inputs: Sequence[Any]) -> dict[str, Any] | None:
    """The manifest's `sensors`: the first input's (they have the same columns); None when no input has any."""
    return next((d.sensors for d in inputs if d.sensors is not None), None)
