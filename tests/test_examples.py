"""The numbered examples run and show what they say."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_01_tracker_noise() -> None:
    assert len(_load("01_tracker_noise").main(repeats=3)["rows"]) == 6


@pytest.mark.parametrize("algorithm", ["paper", "best"])
def test_02_correction_cycle(algorithm: str) -> None:
    assert _load("02_correction_cycle").main(algorithm=algorithm)["converged"]


def test_03_cube_test() -> None:
    rows = _load("03_cube_test").main()["rows"]
    assert len(rows) == 3 and all(r["converged"] for r in rows)


def test_04_gain_sweep() -> None:
    # Small: two gains, two runs each. A larger gain corrects more per block: never slower.
    rows = _load("04_gain_sweep").main(kps=(0.5, 1.0), runs=2, trials=2)["rows"]
    assert [r["kp"] for r in rows] == [0.5, 1.0]
    assert rows[1]["table_s"] <= rows[0]["table_s"]


def test_05_session() -> None:
    out = _load("05_session").main()
    assert out["first"]["converged"] and out["second"]["converged"] and out["runs"] == 2
    assert "allowed" in out["refused"]


def test_06_calibration() -> None:
    r = _load("06_calibration").main(configurations=60)
    assert r["rank"] == 27 and r["measured"] == 60
    assert r["held_out_after_mm"] < 0.5 * r["held_out_before_mm"]
    assert r["open_loop_mm"]["calibrated"] < r["open_loop_mm"]["nominal"]
