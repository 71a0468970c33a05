"""The paper's C-Track data analysis, reproduced: every figure within ±25 % of the paper's."""

from __future__ import annotations

import numpy as np
import pytest

from engine.reproduce.noise import block_rms, peak_to_peak, reproduce_noise


def test_block_rms_and_peak_to_peak_by_hand() -> None:
    V = np.arange(40, dtype=float).reshape(20, 2) + 100.0
    blocks = block_rms(V, 10)
    assert blocks.shape == (2, 2)
    np.testing.assert_allclose(blocks[0, 0], np.sqrt(np.mean((100.0 + 2 * np.arange(10)) ** 2)))
    np.testing.assert_allclose(peak_to_peak(V), [38.0, 38.0])


@pytest.fixture(scope="module")
def result() -> dict:
    return reproduce_noise("lrmate200ic", repeats=30, seed=100)


def test_shape(result: dict) -> None:
    assert result["item"] == "noise"
    assert len(result["rows"]) == 6
    for row in result["rows"]:
        assert {"quantity", "unit", "paper", "sim"} <= set(row)


def test_within_25_percent_of_the_paper(result: dict) -> None:
    for row in result["rows"]:
        assert row["sim"] == pytest.approx(row["paper"], rel=0.25), row["quantity"]


def test_filter_reduces_the_spread_by_the_papers_order(result: dict) -> None:
    raw = [r["sim"] for r in result["rows"][:3]]
    filtered = [r["sim"] for r in result["rows"][3:]]
    reduction = 1 - np.array(filtered) / np.array(raw)
    assert np.all((reduction > 0.5) & (reduction < 0.85))  # the paper: "up to 75 %"


def test_feedback_at_the_tcp_is_finer_than_the_papers_tolerance(result: dict) -> None:
    # The loop feeds back the TCP: after equation 5 its spread must sit well inside the
    # ±0.050 mm / ±0.050° the paper reaches, or no controller could verify convergence.
    filtered = [r for r in result["tcp"] if "RMS of 10" in r["quantity"]]
    assert len(filtered) == 6
    for r in filtered:
        assert r["sim_p95"] < 0.05, r["quantity"]
