"""The Monte Carlo benchmark of the cycles: its draws and its bound, by hand (no timing)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.bench.dpc import bench_dpc, initial_error, lower_bound_s
from engine.cell.description import load_cell
from engine.reproduce.tables import TABLE_1


def test_initial_errors_are_of_the_papers_size() -> None:
    rng = np.random.default_rng(0)
    draws = np.array([initial_error(TABLE_1, rng) for _ in range(2000)])
    ratio = np.abs(draws) / np.abs(TABLE_1)
    assert ratio.min() >= 0.5 and ratio.max() <= 1.2
    assert 0.4 < np.mean(draws > 0) < 0.6  # both signs


def test_dpm_lower_bound_by_hand() -> None:
    spec = load_cell("lrmate200ic")
    ctl = spec.controller
    # The slowest axis at the DPM rate: 17.5 mm at 0.35 mm / 8 ms, or 2° at 0.03° / 8 ms.
    slowest = max(
        17.5e-3 / (ctl.dpm.max_per_itp_pos / ctl.itp),
        np.radians(2.0) / (ctl.dpm.max_per_itp_rot / ctl.itp),
    )
    expected = 2 / spec.tracker.rate + spec.tracker.latency + slowest
    assert lower_bound_s("lrmate200ic", "dpm") == pytest.approx(expected)


def test_bench_reports_every_row() -> None:
    out = bench_dpc(2, robots=("lrmate200ic",), modes=("dpm",), workers=1)
    assert [(r["algorithm"]) for r in out["rows"]] == ["paper", "best"]
    for row in out["rows"]:
        assert {"success_rate", "median_time_s", "p95_time_s"} <= set(row)
    assert out["iteration_us"]["paper"] > 0 and out["iteration_us"]["best"] > 0
