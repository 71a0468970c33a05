"""Deriving the tracker noise from the paper's record: constants, Jacobian, the cell files'
values kept current, and the registration's noise against Fitzpatrick's TRE formula."""

from __future__ import annotations

import numpy as np
import pytest

from engine.cell.description import CellSpec
from engine.geometry import make_transform, register, rot_z, tre_factor
from engine.reproduce.noise import PAPER_RAW_MM, PAPER_RMS_MM
from engine.sim.cell import SimCell
from engine.tracker.noise_fit import expected_ranges, fit_noise, tcp_jacobian


def test_expected_ranges_of_white_noise_match_the_d2_table() -> None:
    # Mean range of n normal samples (the d2 constants of quality control): 5.015 (n = 100),
    # 3.078 (n = 10); 10 block means of 10 have σ/√10.
    a_w, b_w, a_d, b_d = expected_ranges(100, 10, phi=0.0, samples=20_000)
    assert a_w == pytest.approx(5.015, rel=0.01)
    assert b_w == pytest.approx(3.078 / np.sqrt(10), rel=0.01)
    assert a_d == pytest.approx(a_w, rel=0.02) and b_d == pytest.approx(b_w, rel=0.03)
    _, _, a_slow, b_slow = expected_ranges(100, 10, phi=0.999999, samples=2_000)
    assert a_slow < 0.05 and b_slow < 0.05  # a frozen drift has no spread


def test_jacobian_at_the_centroid_is_the_mean() -> None:
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.1, 0.1, (7, 3))
    T = make_transform(rot_z(0.4), [0.1, -0.2, 2.0])
    J = tcp_jacobian(pts, T, pts.mean(axis=0))
    for i in range(7):
        np.testing.assert_allclose(J[:, i, :], np.eye(3) / 7, atol=1e-7)


def test_cell_files_hold_the_derived_values(lrmate_spec: CellSpec, m20ia_spec: CellSpec) -> None:
    cell = SimCell("lrmate200ic", seed=0)
    pts = cell.spec.model("tool").points
    fit = fit_noise(
        np.array(PAPER_RAW_MM) * 1e-3,
        np.array(PAPER_RMS_MM) * 1e-3,
        points_model=pts,
        T_C_M=cell.tracker.T_C_B @ cell.true_tool_pose(),
        p_M=pts.mean(axis=0),
        reference_distance=lrmate_spec.tracker.noise.reference_distance,
        rate=lrmate_spec.tracker.rate,
        drift_tau=lrmate_spec.tracker.noise.drift_tau,
    )
    for spec in (lrmate_spec, m20ia_spec):  # one tracker, the same parameters in both cells
        noise = spec.tracker.noise
        held = np.array([*noise.sigma_lateral, noise.sigma_depth])
        np.testing.assert_allclose(held, fit.sigma_target, rtol=0.02)
        np.testing.assert_allclose(noise.drift_sigma, fit.drift_sigma, rtol=0.02)


def test_registration_noise_follows_fitzpatrick(lrmate_spec: CellSpec) -> None:
    # Isotropic noise σ on every target: the mean squared error of the fitted TCP must be
    # 3σ²/N · TRE factor², independently of our implementation of either.
    rng = np.random.default_rng(2)
    pts = lrmate_spec.model("tool").points
    sigma = 0.05e-3
    errors = []
    for _ in range(4000):
        reg = register(pts, pts + rng.normal(0, sigma, pts.shape))
        errors.append(reg.T_meas_model[:3, 3])  # the TCP is the model origin
    mse = float(np.mean(np.sum(np.array(errors) ** 2, axis=1)))
    expected = 3 * sigma**2 / len(pts) * tre_factor(pts, np.zeros(3)) ** 2
    assert mse == pytest.approx(expected, rel=0.06)


def test_tool_design_keeps_the_tcp_close_to_the_centroid(
    lrmate_spec: CellSpec, m20ia_spec: CellSpec
) -> None:
    for spec in (lrmate_spec, m20ia_spec):
        pts = spec.model("tool").points
        assert tre_factor(pts, pts.mean(axis=0)) == pytest.approx(1.0)
        assert tre_factor(pts, np.zeros(3)) == pytest.approx(1.3, abs=0.05)  # the files' claim
