"""A command's options derived from its config dataclass: one source for every flag.

Each flag is a `Flag` naming a field of the stage's config dataclass; its type, default, choices and help
come from the field (its annotation, its default, its line under `Attributes:` in the class docstring), so a
flag cannot disagree with its field. `values()` maps the parsed arguments back onto the fields. The config
modules import no heavy room, so `--help` stays fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MISSING = dataclasses.MISSING


TASK_SPEC = "NAME|FILE"  # the metavar of a --task that names a task spec: the CLI checks its [recipe] first


@dataclass(frozen=True)
class Flag:
    """One command-line option of a config field.

    Attributes:
        field: the config dataclass field it sets.
        flag: the option's name ("--out"; default "--field-name"); a name without dashes is positional.
        parse: the argparse `type` (default: from the field's annotation).
        convert: maps the parsed value onto the field's value (default: unchanged).
        choices: the valid values (default: a Literal annotation's, else none).
        metavar: the value's name in the usage line.
        help: replaces the docstring line (where the command line needs its own words).
        unset: the option's default is None, "not given" (`train --preset` fills it), and the help names the
            field's default.
        required: an option that must be given.
        nargs: argparse nargs (a tuple of paths: "+").
    """

    field: str
    flag: str | None = None
    parse: Callable[[str], Any] | None = None
    convert: Callable[[Any], Any] | None = None
    choices: Sequence[Any] | None = None
    metavar: str | None = None
    help: str | None = None
    unset: bool = False
    required: bool = False
    nargs: str | None = None

    def option(self) -> str:
        return self.flag or "--" + self.field.replace("_", "-")


def field_help(cls: type) -> dict[str, str]:
    """name -> its text under `Attributes:` in the class docstring (continuation lines joined)."""
    doc = cls.__doc__ or ""
    found: dict[str, str] = {}
    section = doc.split("Attributes:", 1)[1] if "Attributes:" in doc else ""
    name = None
    for line in section.splitlines():
        m = re.match(r"^\s{8}(\w+): (.*)$", line)
        if m:
            name = m.group(1)
            found[name] = m.group(2).strip()
        elif name is not None and line.startswith(" " * 12):
            found[name] += " " + line.strip()
        elif line.strip():
            name = None
    return found


def minutes_list(text: str) -> tuple[float, ...]:
    """`4,8,12` -> (4.0, 8.0, 12.0): positive minutes."""
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated minutes like 4,8,12, got {text!r}") from None
    if not values or any(not v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"minutes must be positive, got {text!r}")
    return values


def int_list(text: str) -> tuple[int, ...]:
    """`0,1` -> (0, 1): one or more integers (training seeds)."""
    try:
        seeds = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        seeds = ()
    if not seeds:
        raise argparse.ArgumentTypeError(f"expected comma-separated training seeds like 0,1, got {text!r}")
    return seeds


def names_list(text: str) -> tuple[str, ...]:
    """`default,holdout` -> ("default", "holdout"): one or more names or paths."""
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names like default,holdout, got {text!r}")
    return names


def positive_float(text: str) -> float:
    """A number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _parts(annotation: Any) -> tuple[Any, bool]:
    """The annotation without None, and whether None was in it."""
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return (args[0] if len(args) == 1 else str), len(args) < len(typing.get_args(annotation))
    return annotation, False


def _parser_of(annotation: Any) -> tuple[Callable[[str], Any] | None, Sequence[Any] | None]:
    """The argparse type (None for a flag) and choices of a field's annotation."""
    base, _ = _parts(annotation)
    if typing.get_origin(base) is typing.Literal:
        return str, typing.get_args(base)
    if typing.get_origin(base) is tuple:
        item = typing.get_args(base)[0]
        return {float: minutes_list, str: names_list, int: int_list}.get(item, Path), None
    if base is bool:
        return None, None
    return base if base in (int, float, str, Path) else str, None


def _default(field: dataclasses.Field[Any]) -> Any:
    if field.default is not MISSING:
        return field.default
    if field.default_factory is not MISSING:
        return field.default_factory()
    return MISSING


def _shown(value: Any) -> str:
    if isinstance(value, tuple):
        return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def add_flags(parser: argparse.ArgumentParser, cls: type, flags: Sequence[Flag]) -> None:
    """Adds one option per flag, typed and documented by its field of `cls`."""
    hints = typing.get_type_hints(cls)
    by_name = {f.name: f for f in dataclasses.fields(cls)}
    docs = field_help(cls)
    for flag in flags:
        field = by_name[flag.field]
        parse, choices = _parser_of(hints[flag.field])
        parse = flag.parse or parse
        choices = flag.choices if flag.choices is not None else choices
        default = _default(field)
        text = (flag.help or docs.get(flag.field, "")).rstrip(".")
        if not (default is MISSING or default is None or default is False or default in ("", (), {})):
            text += f" (default: {_shown(default)})"
        kwargs: dict[str, Any] = {"help": text.replace("%", "%%")}
        option = flag.option()
        if not option.startswith("-"):
            parser.add_argument(flag.field, type=parse or str, nargs=flag.nargs, metavar=flag.metavar, **kwargs)
            continue
        kwargs.update(dest=flag.field, metavar=flag.metavar, required=flag.required or default is MISSING)
        if parse is None:  # a bool field
            action = "store_true" if default is False and not flag.unset else argparse.BooleanOptionalAction
            kwargs.pop("metavar")
            parser.add_argument(option, action=action, default=None if flag.unset else default, **kwargs)
            continue
        kwargs.update(type=parse, choices=choices, nargs=flag.nargs)
        parser.add_argument(option, default=None if flag.unset or default is MISSING else default, **kwargs)
    registry = parser.get_default("config_flags") or []
    parser.set_defaults(config_flags=[*registry, (cls, tuple(flags))])


def values(args: argparse.Namespace, cls: type, *, skip_unset: bool = False) -> dict[str, Any]:
    """The fields of `cls` its flags set, from the parsed arguments (an unset flag left out with skip_unset)."""
    out: dict[str, Any] = {}
    for registered, flags in args.config_flags:
        if registered is not cls:
            continue
        for flag in flags:
            value = getattr(args, flag.field)
            if skip_unset and flag.unset and value is None:
                continue
            out[flag.field] = flag.convert(value) if flag.convert else value
    return out
