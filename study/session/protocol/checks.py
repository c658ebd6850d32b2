"""Checking a protocol file: every message names the file, the key and the fix (a one-sentence
`study.errors.UserError`), plus the checks of ids and numbers the protocol's tables share."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from study.errors import UserError

MAX_SEED = 2**32 - 1
# Allowed range (inclusive unless noted) of each scripted parameter: (low, high, low_open).
PARAM_RANGES: dict[str, tuple[float, float, bool]] = {
    "error_rate": (0.0, 1.0, False), "coarse_rate": (0.0, 1.0, False),
    "rt_median": (0.0, 3600.0, True), "rt_sigma": (0.0, 3.0, False), "rt_min": (0.0, 3600.0, False),
}
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
ID_RULE = "1-64 characters: letters, digits, '_', '.' or '-', starting with a letter or digit"


def id_problem(value: str) -> str | None:
    """Why `value` cannot be a study or participant id (it names files and folders), or None."""
    if value in (".", "..") or not ID_PATTERN.fullmatch(value):
        return f"{value!r} is not a usable id (it names files); use {ID_RULE}"
    return None


class Checker:
    """Collects the protocol file's name into every message."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, problem: str, fix: str) -> UserError:
        return UserError(f"{self.path}: [{key}] {problem}; {fix}")

    def get(self, table: dict, key: str, where: str, kind: type | tuple[type, ...], required: bool = True,
            default: Any = None) -> Any:
        if key not in table:
            if required:
                raise self.fail(f"{where}.{key}".strip("."), "is missing", f"add `{key} = ...`")
            return default
        value = table[key]
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if not ok and kind is int and isinstance(value, float):
            raise self.fail(f"{where}.{key}".strip("."), f"must be a whole number, got {value!r}",
                            "write it without a decimal point or exponent")
        if not ok:
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise self.fail(f"{where}.{key}".strip("."), f"must be {names}, got {type(value).__name__} {value!r}",
                            "fix its type")
        return value

    def int_in(self, table: dict, key: str, where: str, low: int, high: int, required: bool = True,
               default: int | None = None) -> int:
        """An int within [low, high]."""
        value = self.get(table, key, where, int, required=required, default=default)
        if not low <= value <= high:
            raise self.fail(f"{where}.{key}".strip("."), f"must be within {low}..{high}, got {value}",
                            f"give a number from {low} to {high}")
        return value

    def no_unknown(self, table: dict, allowed: set[str], where: str) -> None:
        for key in table:
            if key not in allowed:
                raise self.fail(f"{where}.{key}".strip("."), "is not a known key",
                                f"remove it or use one of {sorted(allowed)}")


def number(c: Checker, key: str, v: object) -> float:
    """A scripted parameter: a finite number within PARAM_RANGES[name]."""
    name = key.rsplit(".", 1)[1]
    if not isinstance(v, int | float) or isinstance(v, bool):
        raise c.fail(key, f"must be a number, got {v!r}", "fix its type")
    low, high, low_open = PARAM_RANGES[name]
    x = float(v)
    if not math.isfinite(x) or x > high or x < low or (low_open and x == low):
        span = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise c.fail(key, f"must be a finite number within {span}, got {v!r}", "give a value in that range")
    return x


def unique_id(c: Checker, table: dict, where: str, seen: set[str], what: str) -> str:
    """The `id` of `table`: a valid id (study.session.protocol.load.id_problem) not used before in `seen`."""
    value = c.get(table, "id", where, str)
    if (problem := id_problem(value)) is not None:
        raise c.fail(f"{where}.id", problem.split("; ")[0], problem.split("; ")[1])
    if value in seen:
        raise c.fail(f"{where}.id", f"duplicate {what} id {value!r}", f"give every {what} its own id")
    seen.add(value)
    return value
