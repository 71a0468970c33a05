"""Typed, validated reads from a parsed TOML table; every error names the file and the field."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.errors import ConfigError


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
                raise self._fail(key, f"is not a known field here; known: {sorted(self._used)}")
        for child in self._children:
            child.check_unknown()

    def _get(self, key: str, default: Any = None) -> Any:
        self._used.add(key)
        if key not in self.data and default is None:
            raise self._fail(key, "is missing")
        return self.data.get(key, default)

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _fail(self, key: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.path}: field '{self._name(key)}' {problem}")

    def has(self, key: str) -> bool:
        self._used.add(key)
        return key in self.data

    def table(self, key: str) -> Table:
        value = self._get(key)
        if not isinstance(value, dict):
            raise self._fail(key, "is not a table")
        child = Table(value, self.path, self._name(key))
        self._children.append(child)
        return child

    def tables(self, key: str) -> list[Table]:
        value = self._get(key)
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self._fail(key, "is not an array of tables ([[...]])")
        children = [Table(v, self.path, f"{self._name(key)}[{i}]") for i, v in enumerate(value)]
        self._children += children
        return children

    def string(self, key: str, default: str | None = None, *, choices: tuple[str, ...] = ()) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self._fail(key, f"must be a string, got {value!r}")
        if choices and value not in choices:
            raise self._fail(key, f"is {value!r}; allowed: {', '.join(choices)}")
        return value

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        lo: float = -math.inf,
        hi: float = math.inf,
        lo_open: bool = False,
    ) -> float:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self._fail(key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self._fail(key, f"must be finite, got {value}")
        if value < lo or value > hi or (lo_open and value == lo):
            low = f"> {lo}" if lo_open else f">= {lo}"
            raise self._fail(key, f"= {value} is out of range; allowed: {low} and <= {hi}")
        return value

    def integer(self, key: str, default: int | None = None, *, lo: int = 0, hi: int = 2**31) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self._fail(key, f"must be an integer, got {value!r}")
        if not lo <= value <= hi:
            raise self._fail(key, f"= {value} is out of range; allowed: {lo} to {hi}")
        return value

    def boolean(self, key: str, default: bool | None = None) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self._fail(key, f"must be true or false, got {value!r}")
        return value

    def vector(
        self,
        key: str,
        n: int | None = 3,
        default: list[float] | None = None,
        *,
        lo: float = -math.inf,
        hi: float = math.inf,
    ) -> NDArray[np.float64]:
        value = self._get(key, default)
        if not isinstance(value, list) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            raise self._fail(key, f"must be a list of numbers, got {value!r}")
        if n is not None and len(value) != n:
            raise self._fail(key, f"must have {n} numbers, got {len(value)}")
        arr = np.array(value, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise self._fail(key, f"must be finite, got {value}")
        if np.any(arr < lo) or np.any(arr > hi):
            raise self._fail(key, f"= {value} is out of range; allowed: {lo} to {hi}")
        return arr

    def points(self, key: str, *, min_count: int = 1) -> NDArray[np.float64]:
        value = self._get(key)
        if not isinstance(value, list) or len(value) < min_count:
            raise self._fail(key, f"must be a list of at least {min_count} [x, y, z] points")
        rows = []
        for i, row in enumerate(value):
            if (
                not isinstance(row, list)
                or len(row) != 3
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
            ):
                raise self._fail(f"{key}[{i}]", f"must be [x, y, z] numbers, got {row!r}")
            rows.append(row)
        arr = np.array(rows, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise self._fail(key, "must be finite (no NaN or inf)")
        return arr
