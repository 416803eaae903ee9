"""Typed, range-checked reads of a spec's tables (task specs, their `[variation]`, condition files): each bad
value becomes one line naming the file, the key and what is valid."""

from __future__ import annotations

import math
import re
from typing import Any

_MISSING = object()
# A name a spec gives (the task's, an object's, a part's, a camera's): 1-64 lowercase letters, digits, - or _.
NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class _Reader:
    """Typed, range-checked reads of one table; each bad value appends one line to `errors`.

    A value that is missing is reported with the rule it must follow; a table that is missing (reported where
    it was required) or not a table is one line, and its keys are then not reported one by one.
    """

    def __init__(self, where: str, errors: list[str], table: Any, prefix: str, known: set[str]) -> None:
        self.where, self.errors, self.prefix = where, errors, prefix
        self.table = table if isinstance(table, dict) else {}
        self.absent = not isinstance(table, dict)
        if self.absent and table is not _MISSING and table is not None:
            self.bad("", table, "must be a table")
        for key in sorted(set(self.table) - known):
            self.errors.append(f"{where}: unknown key {prefix}{key}; valid keys: {', '.join(sorted(known))}")

    def bad(self, key: str, value: Any, rule: str) -> None:
        name = (self.prefix + key).rstrip(".") or "(top level)"
        shown = "" if value is _MISSING else f" = {value!r}"
        self.errors.append(f"{self.where}: {name}{shown}: {rule}")

    def get(self, key: str, default: Any = _MISSING, rule: str = "") -> Any:
        """The value (None in an absent table); a missing required one is reported with its `rule`."""
        if self.absent:
            return None
        value = self.table.get(key, default)
        if value is _MISSING:
            self.bad(key, _MISSING, f"is required; it {rule}" if rule else "is required")
            return None
        return value

    def number(
        self, key: str, default: Any, lo: float, hi: float, unit: str = "", open_lo: bool = False, open_hi: bool = False
    ) -> Any:
        rule = f"must be a number in {'(' if open_lo else '['}{lo:g}, {hi:g}{')' if open_hi else ']'}{unit}"
        value = self.get(key, default, rule)
        if value is None:
            return None
        if _is_number(value) and (value > lo if open_lo else value >= lo) and (value < hi if open_hi else value <= hi):
            return float(value)
        self.bad(key, value, rule)
        return None

    def integer(self, key: str, default: Any, lo: int, hi: int, unit: str = "") -> Any:
        """A whole number in [lo, hi] (written without a fraction: `224`, not `224.0`)."""
        rule = f"must be an integer in [{lo}, {hi}]{unit}"
        value = self.get(key, default, rule)
        if value is None:
            return None
        if type(value) is int and lo <= value <= hi:
            return value
        self.bad(key, value, rule)
        return None

    def choice(self, key: str, default: Any, valid: tuple[Any, ...], unit: str = "") -> Any:
        """One of `valid` (numbers compare by value: `125` is `125.0`); text is matched exactly."""
        rule = f"must be one of {', '.join(f'{v:g}' if _is_number(v) else str(v) for v in valid)}{unit}"
        value = self.get(key, default, rule)
        if value is None:
            return None
        for v in valid:
            same_kind = (_is_number(v) and _is_number(value)) or (isinstance(v, str) and isinstance(value, str))
            if same_kind and value == v:
                return v
        self.bad(key, value, rule)
        return None

    def numbers(self, key: str, default: Any, count: int, lo: float, hi: float, unit: str = "") -> Any:
        rule = f"must be {count} number{'s' if count > 1 else ''} in [{lo:g}, {hi:g}]{unit}"
        value = self.get(key, default, rule)
        if value is None:
            return None
        if isinstance(value, list) and len(value) == count and all(_is_number(v) and lo <= v <= hi for v in value):
            return tuple(float(v) for v in value)
        self.bad(key, value, rule)
        return None

    def direction(self, key: str, default: Any) -> Any:
        """3 numbers in [-1, 1], not all zero (a direction; normalised where it is used)."""
        value = self.numbers(key, default, 3, -1.0, 1.0)
        if value is not None and math.hypot(*value) < 1e-6:
            self.bad(key, list(value), "must be a non-zero direction")
            return None
        return value

    def span(self, key: str, default: Any, lo: float, hi: float, unit: str = "") -> Any:
        value = self.numbers(key, default, 2, lo, hi, unit)
        if value is not None and value[0] > value[1]:
            self.bad(key, list(value), "must be [low, high] with low <= high")
            return None
        return value

    def text(self, key: str, default: Any = _MISSING, pattern: re.Pattern[str] | None = None) -> Any:
        rule = "must be text" if pattern is None else "must be lowercase letters, digits, - or _ (1-64)"
        value = self.get(key, default, rule)
        if value is None:
            return None
        if not isinstance(value, str) or (pattern is not None and not pattern.match(value)):
            self.bad(key, value, rule)
            return None
        return value

    def flag(self, key: str, default: bool) -> Any:
        value = self.get(key, default)
        if value is None:
            return None
        if not isinstance(value, bool):
            self.bad(key, value, "must be true or false")
            return None
        return value

    def tables(self, key: str, required: bool) -> list[Any]:
        rule = "must be a non-empty list of tables"
        if key not in self.table and not required:
            return []
        value = self.get(key, _MISSING, f"{rule} ([[{self.prefix}{key}]])")
        if value is None:
            return []
        if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
            self.bad(key, value if not isinstance(value, list) else f"{len(value)} entries", rule)
            return []
        return value
