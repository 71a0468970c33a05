"""The stepwise cycle's estimate at rest, against the closed forms it implements."""

from __future__ import annotations

import numpy as np
import pytest

from engine.dpc.rest_estimate import EXECUTION, RestEstimate, frames_to_confirm


def test_frames_alone_give_their_mean_and_standard_error() -> None:
    rng = np.random.default_rng(0)
    Z = rng.normal(3e-3, 2e-5, (40, 6))  # a large offset: the arithmetic must not suffer
    est = RestEstimate(np.full(6, 1e-7))
    for z in Z:
        est.add(z)
    mean, sem = est.value()
    np.testing.assert_allclose(mean, Z.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(sem, Z.std(axis=0, ddof=1) / np.sqrt(40), rtol=1e-9)


def test_the_floor_bounds_the_scatter_of_a_few_frames() -> None:
    est = RestEstimate(np.full(6, 30e-6))
    for z in (np.full(6, 10e-6), np.full(6, 10.1e-6)):
        est.add(z)
    _, sem = est.value()
    np.testing.assert_allclose(sem, 30e-6 / np.sqrt(2))  # two equal frames are not certain


def test_what_came_before_a_correction_combines_by_inverse_variance() -> None:
    floor = np.full(6, 30e-6)
    est = RestEstimate(floor)
    before = [np.full(6, 80e-6) + d for d in (1e-6, -1e-6, 2e-6, -2e-6)]
    for z in before:
        est.add(z)
    m0, s0 = est.value()
    u = np.array([80e-6, 0, 0, 0, 0, 0])
    est.corrected(u)
    # Moved by u, uncertain by the execution: 1 % of |u| on every position axis.
    exec_pos = EXECUTION * 80e-6
    np.testing.assert_allclose(est.prior, m0 - u)
    np.testing.assert_allclose(est.prior_var[:3], s0[:3] ** 2 + exec_pos**2)
    np.testing.assert_allclose(est.prior_var[3:], s0[3:] ** 2)  # no rotation was sent
    est.add(np.full(6, 5e-6))
    est.add(np.full(6, 5e-6))
    mean, sem = est.value()
    w_new, w_prior = 2 / floor**2, 1 / est.prior_var
    np.testing.assert_allclose(mean, (5e-6 * w_new + est.prior * w_prior) / (w_new + w_prior))
    np.testing.assert_allclose(sem, 1 / np.sqrt(w_new + w_prior))


def test_frames_to_confirm_by_hand() -> None:
    tol = np.full(6, 50e-6)
    sigma_frame, fixed = np.full(6, 30e-6), np.full(6, 5e-6)
    error = np.array([20e-6, 0, 0, 0, 0, 0])
    var = np.full(6, (30e-6) ** 2 / 2)  # two frames so far
    # X: (50 - 20)/3 = 10 µm of room; 10² - 5² = 75 µm² for the frames: 900/75 = 12 frames
    # in all, 10 more than the two.
    assert frames_to_confirm(error, var, sigma_frame, fixed, tol) == pytest.approx(10.0)
    assert frames_to_confirm(np.full(6, 40e-6), var, sigma_frame, fixed, tol) == np.inf
