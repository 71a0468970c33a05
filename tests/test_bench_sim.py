"""Tests of engine.bench.sim (`dpc bench sim`): the scenario's traffic and the figures reported."""

from __future__ import annotations

import pytest

from engine.bench.sim import QUIET_CPU_REFERENCE, bench_sim, make_cell, run_scenario


def test_the_scenario_moves_streams_and_comes_back_to_rest() -> None:
    """10 s: both models tracked in every frame at 29 Hz, the controller's 125 Hz grid, the
    phases out, DPM, back, rest run through."""
    info = run_scenario(make_cell("lrmate200ic", 0), 10.0)
    assert info["final_phase"] == "rest"
    assert info["frames"] == 291  # exposures at k / 29 s up to 10 s, delivered 30 ms later
    assert info["models_tracked"] == 2 * info["frames"]
    assert info["ticks"] == int(info["sim_seconds"] * 125 + 1e-9)  # periods completed


def test_the_normalised_factor_is_each_run_scaled_by_the_speed_measured_before_it() -> None:
    out = bench_sim("lrmate200ic", seconds=1.0, repeats=1)
    factor = out["sim_seconds"] / out["wall_seconds"][0]
    expected = factor * out["cpu_reference_s"] / QUIET_CPU_REFERENCE
    # The figures are reported rounded (wall times to 0.1 ms): 1 % of slack.
    assert out["realtime_factor_normalised"] == pytest.approx(expected, rel=1e-2)
    assert out["quiet_cpu_reference_s"] == QUIET_CPU_REFERENCE
