"""The reproductions of the paper's repeatability and calibration, on reduced runs: their
records carry the paper's figures beside the simulation's and say whether they agree."""

from __future__ import annotations

import json

import pytest

from engine.cli.main import main
from engine.reproduce.calibration import PAPER_MAX_MM, PAPER_MEAN_MM, reproduce_calibration
from engine.reproduce.repeatability import reproduce_repeatability


def test_repeatability_record() -> None:
    r = reproduce_repeatability(("lrmate200ic",), iso=False)
    (row,) = r["rows"]
    assert row["paper"] == 0.021 and row["within_25pct"] is True
    assert r["robots"]["lrmate200ic"]["paper_test"]["visits"] == 30
    json.dumps(r)  # plain types only


def test_calibration_record_on_a_small_run() -> None:
    """60 configurations, 30 identified: the record holds the paper's two figures, the
    before/after and the truth, and is plain JSON."""
    r = reproduce_calibration(candidates=60, selected=30)
    mean, mx = r["rows"]
    assert (mean["paper"], mx["paper"]) == (PAPER_MEAN_MM, PAPER_MAX_MM)
    assert 0.0 < mean["sim"] < mx["sim"]
    before = {row["quantity"]: row["sim"] for row in r["tcp"]}
    assert before["mean error before calibration"] > 3 * mean["sim"]
    assert r["poses_measured"] == 60 and r["calibration"]["rank"] == 27
    assert len(r["calibration"]["o1_curve"]) == 30
    json.dumps(r)


def test_reproduce_refuses_an_unknown_filter(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["reproduce", "calibration", "--filter", "kalman"])
    assert "invalid choice: 'kalman'" in capsys.readouterr().err


def test_the_comparison_orders_the_three_ways() -> None:
    """A small calibration (60 measured, 30 identified) and 3 desired poses: DPC ends closest
    to the pose, the calibrated model next, the nominal model furthest."""
    from engine.sim.comparison import compare

    r = compare(candidates=60, selected=30, poses=3)
    by = {m["method"]: m for m in r["methods"]}
    assert r["poses"] == 3 and r["dpc_converged"] == 3
    assert by["dpc"]["max_mm"] < by["calibrated"]["mean_mm"] < by["uncalibrated"]["mean_mm"]
    assert by["dpc"]["max_mm"] < 0.06
