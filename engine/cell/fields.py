"""Typed, range-checked reads from a parsed TOML table; every error names the file and the field."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.errors import ConfigError, InputError


@dataclass(frozen=True)
class Range:
    """The values a number of a cell file may take, in the unit the file writes it in.

    ``lo <= value <= hi``, or ``lo < value <= hi`` when ``lo_open`` (a quantity that cannot be
    zero). Both bounds are finite, so a value in range is finite too.
    """

    lo: float
    hi: float
    unit: str = ""  # as the file writes it: "mm", "deg", "s", ...; "" for a pure number
    lo_open: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise InputError(f"a range needs finite bounds lo < hi, got {self.lo}, {self.hi}")

    def holds(self, value: float) -> bool:
        """Whether the value is in the range (never for NaN)."""
        above = self.lo < value if self.lo_open else self.lo <= value
        return above and value <= self.hi

    def _unit(self) -> str:
        return f" {self.unit}" if self.unit else ""

    def with_unit(self, value: float) -> str:
        """The value as read, with its unit."""
        return f"{value!r}{self._unit()}"

    def __str__(self) -> str:
        low = "<" if self.lo_open else "<="
        return f"{self.lo:g} {low} value <= {self.hi:g}{self._unit()}"


class Table:
    """A view on one TOML table that knows its file and its dotted path, for error messages."""

    def __init__(self, data: dict[str, Any], path: Path, where: str = "") -> None:
        self.data = data
        self.path = path
        self.where = where
        self._used: set[str] = set()
        self._children: list[Table] = []

    def check_unknown(self) -> None:
        """Raise ConfigError for a key no reader asked for (a misspelt field is not ignored)."""
        for key in self.data:
            if key not in self._used:
                raise self.fail(key, f"is not a known field here; known: {sorted(self._used)}")
        for child in self._children:
            child.check_unknown()

    def _get(self, key: str, default: Any = None) -> Any:
        self._used.add(key)
        if key not in self.data and default is None:
            raise self.fail(key, "is missing")
        return self.data.get(key, default)

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, problem: str) -> ConfigError:
        """The error for a field of this table: the file, the field's TOML path, the problem."""
        return ConfigError(f"{self.path}: field '{self._name(key)}' {problem}")

    def has(self, key: str) -> bool:
        self._used.add(key)
        return key in self.data

    def table(self, key: str) -> Table:
        value = self._get(key)
        if not isinstance(value, dict):
            raise self.fail(key, "is not a table")
        child = Table(value, self.path, self._name(key))
        self._children.append(child)
        return child

    def tables(self, key: str) -> list[Table]:
        value = self._get(key)
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.fail(key, "is not an array of tables ([[...]])")
        children = [Table(v, self.path, f"{self._name(key)}[{i}]") for i, v in enumerate(value)]
        self._children += children
        return children

    def string(self, key: str, default: str | None = None, *, choices: tuple[str, ...] = ()) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, got {value!r}")
        if choices and value not in choices:
            raise self.fail(key, f"is {value!r}; allowed: {', '.join(choices)}")
        return value

    def _checked(self, name: str, value: Any, allowed: Range) -> float:
        """One number of the field ``name`` (a key, or a key and its index) checked."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(name, f"must be a number, got {value!r}; allowed: {allowed}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(name, f"must be finite, got {x!r}; allowed: {allowed}")
        if not allowed.holds(x):
            raise self.fail(name, f"= {allowed.with_unit(x)} is out of range; allowed: {allowed}")
        return x

    def number(self, key: str, allowed: Range, default: float | None = None) -> float:
        """A number in ``allowed``, in the file's unit."""
        return self._checked(key, self._get(key, default), allowed)

    def integer(self, key: str, lo: int, hi: int, default: int | None = None) -> int:
        """An integer from ``lo`` to ``hi``: an integer in the file, not a float or a boolean."""
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {value!r}; allowed: {lo} to {hi}")
        if not lo <= value <= hi:
            raise self.fail(key, f"= {value} is out of range; allowed: {lo} to {hi}")
        return value

    def boolean(self, key: str, default: bool | None = None) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, f"must be true or false, got {value!r}")
        return value

    def vector(
        self, key: str, n: int, allowed: Range, default: list[float] | None = None
    ) -> NDArray[np.float64]:
        """``n`` numbers, each in ``allowed``; an error names the element (``key[i]``)."""
        value = self._get(key, default)
        if not isinstance(value, list):
            raise self.fail(key, f"must be a list of {n} numbers, got {value!r}")
        if len(value) != n:
            raise self.fail(key, f"must have {n} numbers, got {len(value)}")
        return np.array(
            [self._checked(f"{key}[{i}]", v, allowed) for i, v in enumerate(value)],
            dtype=np.float64,
        )

    def points(self, key: str, allowed: Range, *, min_count: int = 1) -> NDArray[np.float64]:
        """At least ``min_count`` rows [x, y, z], each number in ``allowed`` (``key[i][j]``)."""
        value = self._get(key)
        if not isinstance(value, list) or len(value) < min_count:
            raise self.fail(key, f"must be a list of at least {min_count} [x, y, z] points")
        rows = []
        for i, row in enumerate(value):
            if not isinstance(row, list) or len(row) != 3:
                raise self.fail(f"{key}[{i}]", f"must be [x, y, z] numbers, got {row!r}")
            rows.append([self._checked(f"{key}[{i}][{j}]", v, allowed) for j, v in enumerate(row)])
        return np.array(rows, dtype=np.float64)
