"""Tests of engine.geometry.registration: exact recovery, noise statistics, hand-built residuals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from engine.errors import GeometryError
from engine.geometry import MaskedFit, make_transform, register, register_masked, rotation_angle

SIGMA = 30e-6  # [m] target localisation noise, C-Track order of magnitude


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    return make_transform(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-2, 2, 3))


def _apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize("n", [3, 4, 8, 30])
def test_recovers_a_known_pose_exactly(n: int) -> None:
    rng = np.random.default_rng(30 + n)
    for _ in range(20):
        model = rng.uniform(-0.1, 0.1, (n, 3))
        T = _random_pose(rng)
        reg = register(model, _apply(T, model))
        np.testing.assert_allclose(reg.T_meas_model, T, atol=1e-12)
        assert reg.rms_residual < 1e-12
        assert reg.n_points == n
        assert reg.residuals.shape == (n,)


def test_three_coplanar_points_never_give_a_reflection() -> None:
    """With 3 points the cross-covariance has rank 2: the determinant correction decides."""
    rng = np.random.default_rng(31)
    for _ in range(200):
        model = rng.uniform(-0.1, 0.1, (3, 3))
        T = _random_pose(rng)
        reg = register(model, _apply(T, model))
        assert np.linalg.det(reg.T_meas_model[:3, :3]) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(reg.T_meas_model, T, atol=1e-12)


def test_noisy_recovery_and_residual_statistics() -> None:
    """Errors of the order of the noise; E[rms²] = σ² (3N - 6) / N (6 fitted parameters)."""
    rng = np.random.default_rng(32)
    n, trials = 8, 400
    rms2 = []
    for _ in range(trials):
        model = rng.uniform(-0.1, 0.1, (n, 3))
        T = _random_pose(rng)
        reg = register(model, _apply(T, model) + rng.normal(0.0, SIGMA, (n, 3)))
        R_err = reg.T_meas_model[:3, :3].T @ T[:3, :3]
        assert rotation_angle(R_err) < 20 * SIGMA / 0.1  # [rad] noise over target spread
        centroid_err = _apply(reg.T_meas_model, model.mean(0)) - _apply(T, model.mean(0))
        assert np.linalg.norm(centroid_err) < 5 * SIGMA
        rms2.append(reg.rms_residual**2)
    assert np.mean(rms2) == pytest.approx(SIGMA**2 * (3 * n - 6) / n, rel=0.1)


def test_mirrored_points_give_a_rotation_and_a_large_residual() -> None:
    rng = np.random.default_rng(33)
    model = rng.uniform(-0.1, 0.1, (8, 3))
    mirrored = model * [-1.0, 1.0, 1.0]
    reg = register(model, _apply(_random_pose(rng), mirrored))
    assert np.linalg.det(reg.T_meas_model[:3, :3]) == pytest.approx(1.0, abs=1e-12)
    assert reg.rms_residual > 0.01  # [m] against a 0.1 m spread


def test_residuals_equal_the_injected_outlier() -> None:
    """Cube corners, one pushed out radially by δ: the fitted rotation stays exact (the
    cross-covariance stays symmetric), the translation moves by δ/N, so the outlier's residual
    is δ (1 - 1/N) and every other residual δ/N."""
    a, delta, n = 0.05, 1e-3, 8
    model = a * np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)], float)
    u = model[0] / np.linalg.norm(model[0])
    T = make_transform(Rotation.from_euler("xyz", [0.3, -0.4, 1.2]).as_matrix(), [1, 2, 3])
    measured = _apply(T, model)
    measured[0] += T[:3, :3] @ (delta * u)
    reg = register(model, measured)
    expected = np.full(n, delta / n)
    expected[0] = delta * (n - 1) / n
    np.testing.assert_allclose(reg.residuals, expected, atol=1e-15)
    assert reg.rms_residual == pytest.approx(delta * math.sqrt(7) / 8, rel=1e-12)
    np.testing.assert_allclose(reg.T_meas_model[:3, :3], T[:3, :3], atol=1e-15)
    np.testing.assert_allclose(reg.T_meas_model[:3, 3], T[:3, 3] + T[:3, :3] @ u * delta / n)


def test_result_is_read_only() -> None:
    model = np.eye(3)
    reg = register(model, model)
    with pytest.raises(ValueError, match="read-only"):
        reg.T_meas_model[0, 3] = 1.0


def test_degenerate_input_raises() -> None:
    rng = np.random.default_rng(34)
    good = rng.uniform(-0.1, 0.1, (5, 3))
    with pytest.raises(GeometryError, match="at least 3"):
        register(good[:2], good[:2])
    with pytest.raises(GeometryError, match="same shape"):
        register(good, good[:4])
    with pytest.raises(GeometryError, match=r"\(N, 3\)"):
        register(good[:, :2], good[:, :2])
    with_nan = good.copy()
    with_nan[2, 1] = np.nan
    with pytest.raises(GeometryError, match="finite"):
        register(good, with_nan)
    with pytest.raises(GeometryError, match="finite"):
        register(np.where(with_nan == with_nan, good, np.inf), good)
    line = np.outer(np.linspace(0.0, 0.2, 5), [1.0, 2.0, -0.5]) + np.array([1.0, 2.0, 3.0])
    with pytest.raises(GeometryError, match="points_model are collinear"):
        register(line, line)
    same = np.tile([1.0, 2.0, 3.0], (4, 1))
    with pytest.raises(GeometryError, match="points_model are coincident"):
        register(same, same)
    with pytest.raises(GeometryError, match="points_measured are collinear"):
        register(good, line)
    with pytest.raises(GeometryError, match="points_measured are coincident"):
        register(good[:4], same)


def test_masked_fit_of_several_models_is_register_of_each() -> None:
    """`MaskedFit` on padded models with masks gives, model by model, `register` on the
    selected targets: the same pose and residual, whatever the unselected rows hold; its
    model side serves new measurements as well as a fit built for them."""
    rng = np.random.default_rng(7)
    model = rng.uniform(-0.1, 0.1, (3, 9, 3))
    mask = rng.random((3, 9)) < 0.8
    mask[:, :4] = True  # at least four targets each
    fit = MaskedFit(model, mask)
    for _ in range(3):
        T = [_random_pose(rng) for _ in range(3)]
        measured = np.array([_apply(T[k], model[k]) for k in range(3)])
        measured += rng.normal(0.0, SIGMA, measured.shape)
        measured[~mask] = rng.uniform(-5, 5, (int((~mask).sum()), 3))  # junk, not selected
        T_fit, rms, _ = fit.fit(np.where(mask[..., None], measured, 0.0))
        again = register_masked(model, np.where(mask[..., None], measured, 0.0), mask)
        for k in range(3):
            ref = register(model[k][mask[k]], measured[k][mask[k]])
            np.testing.assert_allclose(T_fit[k], ref.T_meas_model, atol=1e-12)
            assert rms[k] == pytest.approx(ref.rms_residual, rel=1e-9)
            np.testing.assert_array_equal(again[0][k], T_fit[k])
