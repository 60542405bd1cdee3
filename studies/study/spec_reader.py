"""Reading a parsed study file: typed values of its tables, and errors that name the file, the line and the key.

:mod:`tomllib` gives no positions for semantic errors, so :class:`Locator` finds a key's line in the text itself.
Every error is one :class:`ValueError` of the form ``<file>:<line>: <table>.<key>: <problem>``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

#: A study or case name: it names a results directory, so letters, digits, ``_``, ``-`` and ``.`` only.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class Locator:
    """Finds the line of a key in the TOML text and builds the error that names it."""

    _HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines = text.splitlines()
        self.headers: list[tuple[int, tuple[str, ...]]] = []
        for i, line in enumerate(self.lines, start=1):
            m = self._HEADER.match(line)
            if m:
                parts = tuple(p.strip().strip('"').strip("'") for p in m.group(1).split("."))
                self.headers.append((i, parts))

    def line(self, table: tuple[str, ...], key: str | None = None) -> int | None:
        """Line of ``key`` inside ``[table]`` (or of the header when key is None); None when not found."""
        for k, (start, parts) in enumerate(self.headers):
            if parts != table:
                continue
            if key is None:
                return start
            end = self.headers[k + 1][0] if k + 1 < len(self.headers) else len(self.lines) + 1
            pattern = re.compile(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=")
            for i in range(start + 1, end):
                if pattern.match(self.lines[i - 1]):
                    return i
            return start
        # A key given as a dotted key or an inline table: the first line that names it.
        if key is not None:
            pattern = re.compile(rf"(^|[\s{{,.]){re.escape(key)}\s*=")
            for i, line in enumerate(self.lines, start=1):
                if pattern.search(line):
                    return i
        return None

    def error(self, table: tuple[str, ...], key: str | None, problem: str) -> ValueError:
        """The error for ``problem`` at ``table.key`` (raise it)."""
        line = self.line(table, key)
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        name = ".".join((*table, key) if key else table) or "(top level)"
        return ValueError(f"{where}: {name}: {problem}")


def listing(values: tuple | list) -> str:
    """``"1, 2 or 3"``: the values for an error message."""
    words = [str(v) for v in values]
    if not words:
        return "none"
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"


def sub_table(loc: Locator, data: dict, key: str) -> dict | None:
    """The table ``[key]`` of the top level ``data``; None when it is absent."""
    if key not in data:
        return None
    value = data[key]
    if not isinstance(value, dict):
        raise loc.error((), key, f"must be a table [{key}], got {type(value).__name__}")
    return value


def required_table(loc: Locator, data: dict, key: str) -> dict:
    """The table ``[key]`` of the top level ``data``; an error when it is absent."""
    table = sub_table(loc, data, key)
    if table is None:
        raise loc.error((), key, f"missing table [{key}]")
    return table


def no_unknown_keys(loc: Locator, table: tuple[str, ...], data: dict, known: set[str]) -> None:
    """An error naming the first key of ``data`` that is not in ``known``."""
    for key in data:
        if key not in known:
            raise loc.error(table, key, f"unknown key; allowed: {', '.join(sorted(known))}")


def get(
    loc: Locator,
    table: tuple[str, ...],
    data: dict,
    key: str,
    kind: type,
    required: bool = False,
    default: Any = None,
) -> Any:
    """``data[key]`` checked to be of ``kind`` (a float: any finite number, returned as float); ``default`` when it
    is absent and not ``required``."""
    if key not in data:
        if required:
            raise loc.error(table, key, "missing (required)")
        return default
    value = data[key]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise loc.error(table, key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise loc.error(table, key, f"must be finite, got {value}")
        return value
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise loc.error(table, key, f"must be an integer, got {value!r}")
    if kind is bool and not isinstance(value, bool):
        raise loc.error(table, key, f"must be true or false, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise loc.error(table, key, f"must be a string, got {value!r}")
    return value


def is_number(value: object) -> bool:
    """An int or float, not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def on_grid(loc: Locator, table: tuple[str, ...], key: str, value: float, speeds: tuple[float, ...]) -> None:
    """An error when ``value`` is not one of the study's ``speeds`` (to rounding)."""
    if not any(math.isclose(value, s) for s in speeds):
        raise loc.error(table, key, f"{value} is not on the speed grid {list(speeds)}")
