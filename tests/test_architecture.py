"""The house rules that keep demotape walkable, checked over the package's source (ASTs, nothing imported):
six rooms importing only leftwards, no import circle between any two modules, no room using another's private
modules, one public class per name, small modules and functions."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ("robot", "recorder", "dataset", "trainer", "player", "lab")  # left to right: a room imports leftwards
MAX_MODULE_LINES = 500
MAX_CLI_MODULE_LINES = 350


def _modules() -> dict[str, Path]:
    """demotape's module names -> files (the rooms live at the top of the repository, installed as
    demotape.ROOM)."""
    found = {}
    for top in ("demotape", *ROOMS):
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(("demotape", *parts) if top != "demotape" else parts)
            found[name.removesuffix(".__init__")] = path
    return found


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _absolute(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if _is_package(module) else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def _exports(package: str) -> dict[str, str]:
    """A lazy package's names -> the module defining each (its TYPE_CHECKING imports)."""
    table = {}
    for node in ast.walk(ast.parse(MODULES[package].read_text())):
        if isinstance(node, ast.ImportFrom):
            for alias in node.names:
                table[alias.asname or alias.name] = _absolute(package, node)
    return table


def _imports(module: str) -> set[str]:
    """The demotape modules `module` imports anywhere in it (lazy imports inside functions count: a circle
    hidden by a lazy import is still a circle); `from package import Name` counts as the module of Name."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text())):
        if isinstance(node, ast.Import):
            targets = [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(module, node)
            targets = [(base, a.name) for a in node.names]
        else:
            continue
        for base, name in targets:
            if name is not None and f"{base}.{name}" in MODULES:
                out.add(f"{base}.{name}")
            elif base in MODULES and _is_package(base) and name is not None:
                out.add(_exports(base).get(name, base))
            elif base in MODULES:
                out.add(base)
    out.discard(module)
    return {m for m in out if not _is_package(m)}


GRAPH = {m: _imports(m) for m in MODULES if not _is_package(m)}


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 and parts[1] in ROOMS else None


def _cycles() -> list[list[str]]:
    """Every strongly connected set of two or more modules (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return found


def test_the_checker_sees_the_rooms_and_their_imports() -> None:
    assert {_room(m) for m in GRAPH} >= set(ROOMS)
    assert "demotape.recorder.loop" in GRAPH["demotape.recorder.session"]
    # `from demotape.robot import SimRobot` is an import of the module that defines it
    assert "demotape.robot.sim.robot" in GRAPH["demotape.recorder.session"]


def test_no_import_circle_between_any_two_modules() -> None:
    assert _cycles() == []


def test_a_room_imports_only_the_rooms_to_its_left() -> None:
    wrong = []
    for module, imported in GRAPH.items():
        room = _room(module)
        for other in imported:
            there = _room(other)
            if room is None:
                continue  # demotape/: the CLI may import every room
            if there is None and not other.startswith("demotape.cli"):
                continue  # the shared helpers (errors, _io, _lazy, _version)
            if there is None or ROOMS.index(there) > ROOMS.index(room):
                wrong.append(f"{module} -> {other}")
    assert wrong == []


def test_nothing_below_the_cli_imports_it() -> None:
    assert [
        m
        for m, imported in GRAPH.items()
        if m != "demotape.__main__"
        and not m.startswith("demotape.cli")
        and any(i.startswith("demotape.cli") for i in imported)
    ] == []


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_modules_stay_small(module: str) -> None:
    lines = len(MODULES[module].read_text().splitlines())
    limit = MAX_CLI_MODULE_LINES if module.startswith("demotape.cli") else MAX_MODULE_LINES
    assert lines <= limit, f"{MODULES[module].relative_to(ROOT)}: {lines} lines (at most {limit})"


def test_player_holds_playback_only() -> None:
    assert not any(m.startswith("demotape.lab") for p in GRAPH if p.startswith("demotape.player") for m in GRAPH[p])
    names = {m.rsplit(".", 1)[1] for m in GRAPH if m.startswith("demotape.player.")}
    assert not names & {"deploy", "experiment", "study", "quickstart", "executor", "poses", "_dagger"}


MAX_FUNCTION_LINES = 60


def _statement_imports(module: str) -> set[str]:
    """The demotape modules named in `module`'s import statements, as written (not resolved through a package's
    exports: a room's `__init__` may re-export names defined in its own private modules)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(module, node)
            out |= {f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names}
    return {m for m in out if m.startswith("demotape.")}


def _room_of(module: str) -> str | None:
    """The room a module or a room's package belongs to (None: the shared helpers and the CLI)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ROOMS else None


def _private_to_its_room(module: str) -> bool:
    """A module another room may not import: any part of its name below the room starts with an underscore."""
    return _room(module) is not None and any(p.startswith("_") for p in module.split(".")[2:])


def test_no_room_imports_another_rooms_underscore_module() -> None:
    wrong = [
        f"{module} -> {other}"
        for module in MODULES
        for other in _statement_imports(module)
        if _private_to_its_room(other) and _room_of(other) != _room_of(module)
    ]
    assert wrong == []


def test_no_two_public_classes_share_a_name() -> None:
    where: dict[str, list[str]] = {}
    for module in MODULES:
        for node in ast.parse(MODULES[module].read_text()).body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                where.setdefault(node.name, []).append(module)
    assert {name: mods for name, mods in where.items() if len(mods) > 1} == {}


def test_no_library_function_is_longer_than_a_reader_can_hold() -> None:
    long = [
        f"{MODULES[module].relative_to(ROOT)}:{node.lineno} {node.name}: {node.end_lineno - node.lineno + 1} lines"
        for module in MODULES
        for node in ast.walk(ast.parse(MODULES[module].read_text()))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and (node.end_lineno or node.lineno) - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert long == []


def test_the_house_rules_catch_what_they_are_for() -> None:
    """The rules above would see a breach: a private module of another room, a function's length."""
    assert _private_to_its_room("demotape.robot.sim._mjcf") and not _private_to_its_room("demotape.robot.arm")
    assert not _private_to_its_room("demotape._io")  # shared helpers belong to no room
    assert "demotape.recorder.read" in _statement_imports("demotape.player.session")
