"""Every package's __all__ is sorted and every name in it resolves (mink's once drifted)."""

from __future__ import annotations

import importlib

import pytest

PACKAGES = [
    "demotape",
    "demotape.robot",
    "demotape.recorder",
    "demotape.dataset",
    "demotape.trainer",
    "demotape.player",
    "demotape.lab",
]


@pytest.mark.parametrize("name", PACKAGES)
def test_all_names_resolve_and_are_sorted(name: str) -> None:
    module = importlib.import_module(name)
    exported = list(module.__all__)
    assert exported == sorted(exported)
    for attr in exported:
        assert hasattr(module, attr), f"{name}.__all__ lists {attr!r}, which does not exist"


def test_installing_does_not_shadow_generic_top_level_modules() -> None:
    import importlib.util

    for generic in ("robot", "recorder", "dataset", "trainer", "player", "lab"):
        spec = importlib.util.find_spec(generic)
        assert spec is None or "demotape" not in (spec.origin or ""), generic
