"""Lazy package exports: a room's `__init__` names its public API without importing the modules behind it.

A room's `__init__.py` lists its exports as imports under `if TYPE_CHECKING:` (so type checkers and readers
see them as ordinary imports) and ends with `__getattr__, __dir__ = exports(__name__, __file__)`. The first
access to a name imports its module then. So `import demotape.trainer.config` (what `demotape train --help`
needs) does not import torch, and `demotape --help` imports no heavy room at all.
"""

from __future__ import annotations

import ast
import importlib
import sys
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _type_checking_imports(source: str) -> dict[str, tuple[str, str]]:
    """name -> (relative module, attribute) for every `from .x import a` under `if TYPE_CHECKING:`."""
    found: dict[str, tuple[str, str]] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.level == 1:
                    for alias in stmt.names:
                        found[alias.asname or alias.name] = ("." + (stmt.module or ""), alias.name)
    return found


class _Package(types.ModuleType):
    """A lazy package that keeps an export whose name is also its module's (`trainer.train` the function,
    not the module `trainer/train.py`): importing that submodule sets the package's attribute to the module,
    which an eager `from .train import train` used to overwrite right after."""

    _exports: dict[str, tuple[str, str]]

    def __setattr__(self, name: str, value: Any) -> None:
        table = self.__dict__.get("_exports", {})
        if isinstance(value, types.ModuleType) and name in table and value.__name__ == f"{self.__name__}.{name}":
            module, attr = table[name]
            if module == f".{name}":
                value = getattr(value, attr)
        super().__setattr__(name, value)


def exports(package: str, init_file: str) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module `__getattr__` and `__dir__` of a package whose exports are its TYPE_CHECKING imports."""
    table = _type_checking_imports(Path(init_file).read_text(encoding="utf-8"))
    module_object = sys.modules[package]
    module_object.__class__ = _Package
    setattr(module_object, "_exports", table)  # noqa: B010 (the attribute only a _Package has)

    def __getattr__(name: str) -> Any:
        try:
            module, attr = table[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module, package), attr)
        setattr(importlib.import_module(package), name, value)  # the next access is a plain lookup
        return value

    def __dir__() -> list[str]:
        return sorted({*table, *importlib.import_module(package).__dict__})

    return __getattr__, __dir__
