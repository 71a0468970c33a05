"""The cell file's field readers: ranges with units, types, and errors naming the element."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from engine.cell.fields import Range, Table
from engine.errors import ConfigError, InputError

FILE = Path("cell.toml")
LATENCY = Range(1e-4, 2.0, "s")
POSITIVE = Range(0.0, 5.0, "mm", lo_open=True)


def _table(**data: object) -> Table:
    return Table({"section": dict(data)}, FILE).table("section")


@pytest.mark.parametrize(
    ("allowed", "value", "holds"),
    [
        (LATENCY, 1e-4, True),  # closed bounds are allowed
        (LATENCY, 2.0, True),
        (LATENCY, 0.0, False),
        (LATENCY, 2.0000001, False),
        (POSITIVE, 0.0, False),  # an open bound is not
        (POSITIVE, 1e-300, True),
        (POSITIVE, math.nan, False),
        (POSITIVE, math.inf, False),
    ],
)
def test_range_holds(allowed: Range, value: float, holds: bool) -> None:
    assert allowed.holds(value) is holds


def test_range_reads_with_its_unit() -> None:
    assert str(LATENCY) == "0.0001 <= value <= 2 s"
    assert str(POSITIVE) == "0 < value <= 5 mm"
    assert str(Range(0.0, 1.9)) == "0 <= value <= 1.9"


@pytest.mark.parametrize(("lo", "hi"), [(1.0, 1.0), (2.0, 1.0), (0.0, math.inf), (math.nan, 1.0)])
def test_range_needs_finite_ordered_bounds(lo: float, hi: float) -> None:
    with pytest.raises(InputError, match="finite bounds"):
        Range(lo, hi)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (0.0, r"'section.t_s' = 0.0 s is out of range; allowed: 0.0001 <= value <= 2 s$"),
        (-1, r"'section.t_s' = -1.0 s is out of range"),
        (1e300, r"'section.t_s' = 1e\+300 s is out of range"),
        (math.nan, r"'section.t_s' must be finite, got nan; allowed: 0.0001 <= value <= 2 s$"),
        (-math.inf, r"'section.t_s' must be finite, got -inf"),
        ("fast", r"'section.t_s' must be a number, got 'fast'; allowed: 0.0001 <= value"),
        (True, r"'section.t_s' must be a number, got True"),
    ],
)
def test_number_refused(value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        _table(t_s=value).number("t_s", LATENCY)
    assert str(err.value).startswith("cell.toml: field ")


def test_number_accepts_an_integer_and_returns_a_float() -> None:
    value = _table(t_s=1).number("t_s", LATENCY)
    assert value == 1.0 and isinstance(value, float)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (7.0, r"'section.n' must be an integer, got 7.0; allowed: 1 to 1024$"),
        (False, r"'section.n' must be an integer, got False"),
        ("7", r"'section.n' must be an integer, got '7'"),
        (0, r"'section.n' = 0 is out of range; allowed: 1 to 1024$"),
        (1025, r"'section.n' = 1025 is out of range"),
    ],
)
def test_integer_refused(value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        _table(n=value).integer("n", 1, 1024)


def test_integer_bounds_allowed() -> None:
    assert _table(n=1).integer("n", 1, 1024) == 1
    assert _table(n=1024).integer("n", 1, 1024) == 1024


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([1.0, 0.0, 2.0], r"'section.v_mm\[1\]' = 0.0 mm is out of range; allowed: 0 < value"),
        ([1.0, 2.0, math.nan], r"'section.v_mm\[2\]' must be finite, got nan"),
        ([True, 2.0, 3.0], r"'section.v_mm\[0\]' must be a number, got True"),
        ([1.0, 2.0], r"'section.v_mm' must have 3 numbers, got 2"),
        (1.0, r"'section.v_mm' must be a list of 3 numbers, got 1.0"),
    ],
)
def test_vector_names_the_element(value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        _table(v_mm=value).vector("v_mm", 3, POSITIVE)


def test_vector_values() -> None:
    assert _table(v_mm=[1, 2.5, 5]).vector("v_mm", 3, POSITIVE).tolist() == [1.0, 2.5, 5.0]


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([[1, 1, 1], [1, 6, 1]], r"'section.p_mm\[1\]\[1\]' = 6.0 mm is out of range"),
        ([[1, 1, 1], [1, 1, math.inf]], r"'section.p_mm\[1\]\[2\]' must be finite, got inf"),
        ([[1, 1, 1], [1, 1]], r"'section.p_mm\[1\]' must be \[x, y, z\] numbers"),
        ([[1, 1, 1]], r"'section.p_mm' must be a list of at least 2 \[x, y, z\] points"),
    ],
)
def test_points_name_the_element(value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        _table(p_mm=value).points("p_mm", POSITIVE, min_count=2)


def test_missing_and_unknown_fields() -> None:
    with pytest.raises(ConfigError, match=r"'section.t_s' is missing"):
        _table().number("t_s", LATENCY)
    root = Table({"section": {"t_s": 0.1, "t_z": 0.2}}, FILE)
    root.table("section").number("t_s", LATENCY)
    with pytest.raises(ConfigError, match=r"'section.t_z' is not a known field here"):
        root.check_unknown()
