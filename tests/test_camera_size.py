"""Every room's config with a `camera_size` checks it with the one shared check (`robot.config.check_camera_size`):
the same range, a message naming the config's field, the room's own error."""

from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path
from typing import Any

import pytest

from demotape.errors import DemotapeError
from demotape.robot.config import CAMERA_SIZES_PX

ROOMS = ("robot", "recorder", "dataset", "trainer", "player", "lab")


def _configs() -> list[type[Any]]:
    """The dataclasses of every room's config module that have a camera_size field."""
    found = []
    for room in ROOMS:
        module = importlib.import_module(f"demotape.{room}.config")
        for value in vars(module).values():
            if (
                dataclasses.is_dataclass(value)
                and isinstance(value, type)
                and value.__module__ == module.__name__
                and "camera_size" in {f.name for f in dataclasses.fields(value)}
            ):
                found.append(value)
    return found


def _make(cls: type[Any], camera_size: int) -> Any:
    """`cls` with its required fields (paths, all of them) filled in."""
    required = {
        f.name: Path("unused")
        for f in dataclasses.fields(cls)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    return cls(**required, camera_size=camera_size)


def test_the_configs_with_a_camera_size_are_found() -> None:
    assert {c.__name__ for c in _configs()} >= {"RecordConfig", "TeleopConfig", "DeployConfig"}


@pytest.mark.parametrize("cls", _configs(), ids=lambda c: c.__name__)
@pytest.mark.parametrize("size", [CAMERA_SIZES_PX[0] - 1, CAMERA_SIZES_PX[1] + 1, 0])
def test_a_camera_size_outside_the_sims_range_is_refused(cls: type[Any], size: int) -> None:
    low, high = CAMERA_SIZES_PX
    with pytest.raises(
        DemotapeError, match=rf"^{cls.__name__}\.camera_size must be in \[{low}, {high}\] px, got {size}$"
    ):
        _make(cls, size)
    room_error = importlib.import_module(cls.__module__.rsplit(".", 1)[0] + ".errors")
    errors = [
        v
        for v in vars(room_error).values()
        if isinstance(v, type) and issubclass(v, DemotapeError) and v.__module__ == room_error.__name__
    ]
    with pytest.raises(tuple(errors)):  # the config's room's own error
        _make(cls, size)


@pytest.mark.parametrize("cls", _configs(), ids=lambda c: c.__name__)
def test_the_range_edges_are_accepted(cls: type[Any]) -> None:
    for size in CAMERA_SIZES_PX:
        assert _make(cls, size).camera_size == size
