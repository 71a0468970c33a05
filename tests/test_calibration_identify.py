"""Identification against known truth: the cell's true arm (pinocchio) measured with seeded
noise; the estimates, their standard errors and the held-out error checked against it."""

from __future__ import annotations

import numpy as np
import pytest

from engine.calibration.chain import chain_geometry, position_only
from engine.calibration.identify import PoseSet, identify
from engine.calibration.plan import measured_point
from engine.calibration.study import run_study
from engine.errors import CalibrationError

SIGMA = 25e-6  # [m] per axis, the reference study's noise


@pytest.fixture(scope="module")
def noisy():
    return run_study("lrmate200ic", sigma=SIGMA, seed=3, candidates=400, selected=100)


def test_noise_free_measurements_give_the_truth_back() -> None:
    r = run_study("lrmate200ic", sigma=0.0, seed=1, candidates=200, selected=60)
    assert r.identification.rank == 27
    assert r.held_out_truth.max() < 1e-10  # [m]; the reference target is 1e-4 mm
    assert r.start_errors.mean() > 2e-4  # the nominal model was far off (0.4 mm)


def test_the_noise_is_estimated(noisy) -> None:
    """σ̂ from the residuals within 10 % (the fit has 300 − 27 degrees of freedom: the
    standard deviation of σ̂/σ is 1/√(2·273) ≈ 4 %)."""
    assert noisy.identification.sigma == pytest.approx(SIGMA, rel=0.10)


def test_the_held_out_error_is_below_the_noise(noisy) -> None:
    """Against the truth, the prediction is better than one measurement; against the
    measurement, it is the noise itself (the mean of a 3-D normal's length: 1.6 σ)."""
    assert noisy.held_out_truth.mean() < 0.6 * SIGMA
    assert noisy.held_out_truth.max() < 1.6 * SIGMA
    chi3_mean = 2 * np.sqrt(2 / np.pi) * SIGMA
    assert noisy.held_out_measured.mean() == pytest.approx(chi3_mean, rel=0.12)


def test_the_z_scores_are_unit_normal(noisy) -> None:
    """(estimate − truth) / standard error: RMS 1 (for 27 values its spread is 0.14)."""
    z = noisy.z_scores
    assert 0.6 < np.sqrt(np.mean(z**2)) < 1.4
    assert np.abs(z).max() < 4.0


def test_the_standard_errors_match_the_monte_carlo_spread() -> None:
    """The same poses measured 40 times with fresh noise: the spread of each estimate is the
    standard error the covariance gives, to the Monte Carlo's own uncertainty (±11 % for the
    standard deviation of 40 draws)."""
    base = run_study("lrmate200ic", sigma=SIGMA, seed=4, candidates=150, selected=50)
    chosen = base.poses.subset(base.selected)
    truth = base.true_points[list(base.selected)]
    rng = np.random.default_rng(9)
    estimates = []
    for _ in range(40):
        meas = PoseSet(chosen.q, chosen.tau, truth + rng.normal(0.0, SIGMA, truth.shape))
        fit = identify(base.nominal, meas, position_only())
        # Each fit's base is about its own closed-form start: compare them about one.
        x = fit.model.chain.rebased(fit.model.params, base.identification.model.chain.T_ref_1)
        estimates.append(x[list(fit.free.indices)])
    ratio = np.std(estimates, axis=0, ddof=1) / base.identification.std_errors
    assert np.median(ratio) == pytest.approx(1.0, abs=0.15)
    assert ratio.min() > 0.6 and ratio.max() < 1.5


def test_too_few_poses_are_refused(lrmate, lrmate_spec) -> None:
    nominal = chain_geometry(lrmate, measured_point(lrmate_spec)[1])
    q = np.zeros((9, 6))
    with pytest.raises(CalibrationError, match="at least 10 poses"):
        identify(nominal, PoseSet(q, q, np.zeros((9, 3))), position_only())


def test_a_point_on_the_j6_axis_is_refused_with_the_parameters_it_loses(lrmate) -> None:
    from engine.robot.accuracy import random_configurations

    nominal = chain_geometry(lrmate, np.array([0.0, 0.0, 0.15]))
    q = random_configurations(lrmate, 40, np.random.default_rng(0))
    P = np.array([(lrmate.fk(qi) @ [0.0, 0.0, 0.15, 1.0])[:3] for qi in q])
    with pytest.raises(CalibrationError, match=r"rank 25.*J6\.alpha"):
        identify(nominal, PoseSet(q, np.zeros_like(q), P), position_only())


def test_measurements_that_do_not_match_are_refused() -> None:
    with pytest.raises(CalibrationError, match=r"points has shape \(4, 3\); expected \(5, 3\)"):
        PoseSet(np.zeros((5, 6)), np.zeros((5, 6)), np.zeros((4, 3)))
    bad = np.zeros((5, 3))
    bad[2, 1] = np.nan
    with pytest.raises(CalibrationError, match="points holds NaN"):
        PoseSet(np.zeros((5, 6)), np.zeros((5, 6)), bad)


def test_compliance_the_kinematic_model_cannot_follow_and_the_fit_with_c_can() -> None:
    """J2 and J3 sagging by 1.5e-5 rad/(N·m): the kinematic fit's residuals are well above the
    noise (calibration.md: σ̂ above 2σ, mean error above 0.04 mm); with c2 and c3 the fit is
    back to the noise, c2 within 10 % and c3 within three of its standard errors (J3 carries
    only 16 N·m on this arm: its standard error is 16 %)."""
    c = np.array([0.0, 1.5e-5, 1.5e-5, 0.0, 0.0, 0.0])
    kin = run_study("lrmate200ic", sigma=SIGMA, seed=6, candidates=400, compliance=c)
    assert kin.identification.sigma > 2 * SIGMA
    assert kin.held_out_truth.mean() > 0.04e-3
    soft = run_study(
        "lrmate200ic", sigma=SIGMA, seed=6, candidates=400, compliance=c, fit_compliance=True
    )
    assert soft.identification.rank == 29
    assert soft.held_out_truth.mean() < 0.6 * SIGMA
    est = soft.identification.estimates()
    assert est["J2.c"][0] == pytest.approx(1.5e-5, rel=0.10)
    value, se = est["J3.c"]
    assert abs(value - 1.5e-5) < 3 * se
    assert np.sqrt(np.mean(soft.z_scores**2)) < 1.5
