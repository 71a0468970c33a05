"""Tests of engine.tracker.noise: the statistics of each error part, on seeded generators.

Tolerances are several standard errors of the estimate wide for the sample sizes used, and
much narrower than the error a wrong scaling would make (a factor 2 or 4).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from engine.cell.description import NoiseSpec
from engine.tracker.noise import NoiseModel

REF = 2.0  # [m] reference distance
SIGMA_LAT = np.array([31e-6, 22e-6])  # [m] x, y of C at REF
SIGMA_DEPTH = 59e-6  # [m] z of C at REF
DRIFT_SIGMA = np.array([4.3e-6, 7.9e-6, 8.6e-6])  # [m]
TAU = 0.5  # [s]
SYSTEMATIC = 10e-6  # [m]
WAVELENGTH = 1.5  # [m]

FULL = NoiseSpec(
    reference_distance=REF,
    sigma_lateral=SIGMA_LAT,
    sigma_depth=SIGMA_DEPTH,
    drift_sigma=DRIFT_SIGMA,
    drift_tau=TAU,
    systematic=SYSTEMATIC,
    systematic_wavelength=WAVELENGTH,
    seed=0,
)
ZERO = replace(
    FULL, sigma_lateral=np.zeros(2), sigma_depth=0.0, drift_sigma=np.zeros(3), systematic=0.0
)
WHITE_ONLY = replace(ZERO, sigma_lateral=SIGMA_LAT, sigma_depth=SIGMA_DEPTH)
DRIFT_ONLY = replace(ZERO, drift_sigma=DRIFT_SIGMA)
SYSTEMATIC_ONLY = replace(ZERO, systematic=SYSTEMATIC)


def _model(spec: NoiseSpec, seed: int) -> NoiseModel:
    return NoiseModel(spec, np.random.default_rng(seed))


def _white_std(depth: float, seed: int, n: int = 100_000) -> np.ndarray:
    """Per-axis sample standard deviation of n targets at (0, 0, depth), one frame."""
    points = np.tile([0.0, 0.0, depth], (n, 1))
    err = _model(WHITE_ONLY, seed).measure(points, 0.0) - points
    assert np.all(np.abs(err.mean(axis=0)) < 5 * err.std(axis=0) / math.sqrt(n))  # unbiased
    return err.std(axis=0, ddof=1)


def test_white_sigma_per_axis_at_the_reference_distance() -> None:
    # 100 000 samples: the relative standard error of a standard deviation is 0.22 %.
    np.testing.assert_allclose(_white_std(REF, 1), [*SIGMA_LAT, SIGMA_DEPTH], rtol=0.01)


def test_white_sigma_scales_with_range_laterally_and_range_squared_in_depth() -> None:
    near = _white_std(REF, 2)
    far = _white_std(2 * REF, 3)
    np.testing.assert_allclose(far / near, [2.0, 2.0, 4.0], rtol=0.015)
    half = _white_std(REF / 2, 4)
    np.testing.assert_allclose(half / near, [0.5, 0.5, 0.25], rtol=0.015)


def test_sigma_formula() -> None:
    points = np.array([[0.0, 0.0, REF], [0.1, -0.2, 3.0], [0.0, 0.0, 1.7]])
    s = points[:, 2] / REF
    expected = np.column_stack([SIGMA_LAT[0] * s, SIGMA_LAT[1] * s, SIGMA_DEPTH * s * s])
    np.testing.assert_allclose(_model(FULL, 5).sigma(points), expected, rtol=1e-12)


def test_white_noise_is_independent_across_axes_and_targets() -> None:
    n = 50_000
    points = np.tile([0.0, 0.0, REF], (n, 1))
    err = _model(WHITE_ONLY, 6).measure(points, 0.0) - points
    corr = np.corrcoef(err.T)
    np.testing.assert_allclose(corr, np.eye(3), atol=0.02)  # se of a correlation: 1/√n ≈ 0.0045
    lag1 = np.sum(err[1:] * err[:-1], axis=0) / np.sum(err * err, axis=0)
    np.testing.assert_allclose(lag1, 0.0, atol=0.02)


def _drift_series(dt: float, n: int, seed: int) -> np.ndarray:
    noise = _model(DRIFT_ONLY, seed)
    return np.array([noise.drift(k * dt) for k in range(n)])


def _autocorrelation(x: np.ndarray, lag: int) -> np.ndarray:
    x = x - x.mean(axis=0)
    return np.sum(x[lag:] * x[:-lag], axis=0) / np.sum(x * x, axis=0)


def test_drift_is_gauss_markov_with_the_spec_sigma_and_time_constant() -> None:
    """Sampled every τ/2, the lag-τ autocorrelation of a first-order Gauss–Markov process is
    e⁻¹ and the lag-τ/2 one e^(−1/2)."""
    x = _drift_series(TAU / 2, 60_000, seed=7)
    # Effective sample size n (1 − φ)/(1 + φ) ≈ 15 000: σ to about 0.6 %, ρ to about 0.01.
    np.testing.assert_allclose(x.std(axis=0), DRIFT_SIGMA, rtol=0.04)
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=0.05 * DRIFT_SIGMA.max())
    np.testing.assert_allclose(_autocorrelation(x, 2), math.exp(-1.0), atol=0.03)
    np.testing.assert_allclose(_autocorrelation(x, 1), math.exp(-0.5), atol=0.03)
    np.testing.assert_allclose(_autocorrelation(x, 8), math.exp(-4.0), atol=0.03)


def test_drift_correlation_depends_on_elapsed_time_not_on_call_count() -> None:
    """Sampled every τ directly, the lag-1 autocorrelation is already e⁻¹."""
    x = _drift_series(TAU, 30_000, seed=8)
    np.testing.assert_allclose(_autocorrelation(x, 1), math.exp(-1.0), atol=0.03)
    np.testing.assert_allclose(x.std(axis=0), DRIFT_SIGMA, rtol=0.04)


def test_drift_starts_in_steady_state() -> None:
    """The first value of many independent generators already has the spec's σ."""
    first = np.array([_model(DRIFT_ONLY, seed).drift(0.0) for seed in range(3000)])
    np.testing.assert_allclose(first.std(axis=0), DRIFT_SIGMA, rtol=0.06)  # se 1.3 %


def test_drift_is_common_to_all_targets_of_a_frame() -> None:
    rng = np.random.default_rng(9)
    points = np.column_stack([rng.uniform(-1, 1, (500, 2)), rng.uniform(1.7, 3.8, 500)])
    noise = _model(DRIFT_ONLY, 10)
    frames = []
    for t in (0.0, 0.4, 1.0):
        err = noise.measure(points, t) - points
        drift = noise.drift(t).copy()  # t again: the frame's value, not a new step
        assert np.all(np.abs(drift) > 1e-7)
        # Equal up to the rounding of p + e − p (|p| ≤ 3.8 m: ulp 4.4e-16 m).
        np.testing.assert_allclose(err, np.broadcast_to(drift, err.shape), rtol=0, atol=1e-15)
        frames.append(err)
    assert not np.allclose(frames[0][0], frames[2][0], rtol=0, atol=1e-9)
    # Measuring the same exposure in two calls gives the same drift.
    again = noise.measure(points[:3], 1.0) - points[:3]
    np.testing.assert_array_equal(again, frames[2][:3])


def test_drift_is_common_under_white_noise_too() -> None:
    """With white noise on, each target's error minus the drift is zero-mean white noise."""
    n = 40_000
    points = np.tile([0.0, 0.0, REF], (n, 1))
    spec = replace(WHITE_ONLY, drift_sigma=np.full(3, 1e-3))  # drift ≫ white σ
    noise = _model(spec, 11)
    err = noise.measure(points, 0.3) - points
    drift = noise.drift(0.3)
    assert np.all(np.abs(drift) > 1e-5)  # seeded: a draw well clear of zero
    np.testing.assert_allclose(err.mean(axis=0), drift, atol=5 * SIGMA_DEPTH / math.sqrt(n))


def test_systematic_field_is_static_bounded_and_smooth() -> None:
    rng = np.random.default_rng(12)
    points = np.column_stack([rng.uniform(-2, 2, (20_000, 2)), rng.uniform(1.7, 3.8, 20_000)])
    noise = _model(SYSTEMATIC_ONLY, 13)
    e0 = noise.measure(points, 0.0) - points
    e1 = noise.measure(points, 100.0) - points
    np.testing.assert_allclose(e1, e0, rtol=0, atol=1e-15)  # the same at two times
    np.testing.assert_allclose(noise.systematic(points), e0, rtol=0, atol=1e-15)
    assert np.all(np.abs(e0) <= SYSTEMATIC * (1 + 1e-12))
    assert np.all(np.abs(e0).max(axis=0) > 0.95 * SYSTEMATIC)  # it does reach its amplitude
    # Smooth: per axis |e(p + δ) − e(p)| ≤ A · 2π/λ · |δ|.
    step = rng.normal(size=points.shape)
    step *= 1e-3 / np.linalg.norm(step, axis=1, keepdims=True)  # [m] 1 mm
    diff = np.abs(noise.systematic(points + step) - e0)
    assert np.all(diff <= SYSTEMATIC * 2 * math.pi / WAVELENGTH * 1e-3 * (1 + 1e-6))
    assert diff.max() > 0.5 * SYSTEMATIC * 2 * math.pi / WAVELENGTH * 1e-3


def test_systematic_field_belongs_to_the_instrument() -> None:
    # The field is drawn from the spec's seed (the instrument), not from the run's generator.
    points = np.array([[0.1, 0.2, 2.0], [-0.5, 0.3, 3.0]])
    a = _model(SYSTEMATIC_ONLY, 14).systematic(points)
    np.testing.assert_array_equal(_model(SYSTEMATIC_ONLY, 15).systematic(points), a)
    other = replace(SYSTEMATIC_ONLY, seed=SYSTEMATIC_ONLY.seed + 1)
    b = NoiseModel(other, np.random.default_rng(14)).systematic(points)
    assert not np.allclose(b, a, atol=1e-9)


def test_zero_noise_spec_gives_exact_positions() -> None:
    rng = np.random.default_rng(16)
    points = np.column_stack([rng.uniform(-1, 1, (100, 2)), rng.uniform(1.7, 3.8, 100)])
    noise = _model(ZERO, 17)
    for t in (0.0, 0.5, 3.0):
        np.testing.assert_array_equal(noise.measure(points, t), points)


@pytest.mark.parametrize("seed", [18, 19])
def test_same_seed_same_measurements(seed: int) -> None:
    points = np.array([[0.1, 0.2, 2.0], [-0.5, 0.3, 3.0]])
    a, b = _model(FULL, seed), _model(FULL, seed)
    for t in (0.0, 0.1, 0.2):
        np.testing.assert_array_equal(a.measure(points, t), b.measure(points, t))
    other = _model(FULL, seed + 100)
    assert not np.array_equal(other.measure(points, 0.3), a.measure(points, 0.3))


def test_a_site_measured_is_a_measurement() -> None:
    """`site` and `measure_site` split `measure` in two (the site kept for targets at rest):
    the same generator state gives the same measurements, frame after frame."""
    points = np.array([[0.1, -0.2, 2.1], [-0.3, 0.05, 2.6], [0.0, 0.3, 3.0]])
    whole, split = _model(FULL, 4), _model(FULL, 4)
    site = split.site(points)
    for k in range(5):
        t = 0.1 * k
        np.testing.assert_array_equal(whole.measure(points, t), split.measure_site(*site, t))
