"""Tests of engine.geometry.probing: hand-built frames and pivot recovery of a known TCP."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from engine.errors import GeometryError
from engine.geometry import (
    exp_so3,
    fit_321,
    frame_from_321,
    frame_from_three_points,
    make_transform,
    rot_z,
    tcp_from_pivot,
)

T_TIP = np.array([0.01, -0.02, 0.15])  # [m] tool tip in the flange frame
Q_PIVOT = np.array([0.5, 0.1, 0.3])  # [m] pivot point in the base frame


def _apply(T: np.ndarray, point: list[float]) -> np.ndarray:
    return T[:3, :3] @ np.asarray(point) + T[:3, 3]


def _known_frame() -> np.ndarray:
    R = Rotation.from_euler("xyz", [0.2, -0.7, 2.5]).as_matrix()
    return make_transform(R, [0.4, -0.3, 0.9])


def test_three_point_frame_hand_built() -> None:
    o = np.array([1.0, 2.0, 3.0])
    T = frame_from_three_points(o, o + np.array([0.0, 0.5, 0.0]), o + np.array([-0.3, 0.2, 0.0]))
    expected = np.array(
        [[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 2.0], [0.0, 0.0, 1.0, 3.0], [0, 0, 0, 1]]
    )
    np.testing.assert_allclose(T, expected, atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], rot_z(math.pi / 2), atol=1e-15)


def test_three_point_frame_recovers_a_known_frame() -> None:
    T = _known_frame()
    probed = frame_from_three_points(
        _apply(T, [0.0, 0.0, 0.0]), _apply(T, [0.3, 0.0, 0.0]), _apply(T, [-0.1, 0.2, 0.0])
    )
    np.testing.assert_allclose(probed, T, atol=1e-14)


def test_three_point_degenerate_input_raises() -> None:
    o, x = np.zeros(3), np.array([0.1, 0.0, 0.0])
    half_deg = 0.1 * np.array([math.cos(math.radians(0.5)), math.sin(math.radians(0.5)), 0.0])
    with pytest.raises(GeometryError, match=r"collinear: the directions are 0\.5°"):
        frame_from_three_points(o, x, half_deg)
    with pytest.raises(GeometryError, match="collinear"):
        frame_from_three_points(o, x, -half_deg)  # Y point behind the origin, on the X line
    two_deg = 0.1 * np.array([math.cos(math.radians(2.0)), math.sin(math.radians(2.0)), 0.0])
    frame_from_three_points(o, x, two_deg)  # accepted
    with pytest.raises(GeometryError, match="coincide"):
        frame_from_three_points(o, o, two_deg)
    with pytest.raises(GeometryError, match="finite"):
        frame_from_three_points(o, x, [0.0, np.nan, 0.0])


def test_321_frame_recovers_a_known_frame() -> None:
    """Plane on the bottom face, line on the y = 0 side face (tilted), point on the x = 0 end."""
    T = _known_frame()
    plane = [_apply(T, p) for p in ([0.1, 0.1, 0.0], [0.3, 0.1, 0.0], [0.2, 0.25, 0.0])]
    line = [_apply(T, p) for p in ([0.05, 0.0, 0.02], [0.25, 0.0, 0.035])]
    point = _apply(T, [0.0, 0.07, 0.015])
    np.testing.assert_allclose(frame_from_321(plane, line, point), T, atol=1e-14)
    # Plane points listed clockwise seen from +Z flip z (and y).
    flipped = frame_from_321(plane[::-1], line, point)
    np.testing.assert_allclose(flipped[:3, 2], -T[:3, 2], atol=1e-14)
    np.testing.assert_allclose(flipped[:3, 0], T[:3, 0], atol=1e-14)


def test_321_degenerate_input_raises() -> None:
    plane = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    line = np.array([[0.0, -0.01, 0.0], [0.1, -0.01, 0.0]])
    with pytest.raises(GeometryError, match="plane_pts are"):
        frame_from_321([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], line, np.zeros(3))
    with pytest.raises(GeometryError, match="plane normal"):
        frame_from_321(plane, [[0.0, 0.0, 0.0], [0.0, 0.001, 0.1]], np.zeros(3))
    with pytest.raises(GeometryError, match=r"line_pts.*coincide"):
        frame_from_321(plane, [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], np.zeros(3))
    with pytest.raises(GeometryError, match="shape"):
        frame_from_321(plane[:2], line, np.zeros(3))


def _pivot_poses(rng: np.random.Generator, n: int, max_tilt: float) -> list[np.ndarray]:
    """Flange poses that keep the tip on the pivot: p_i = q - R_i t."""
    base = Rotation.from_euler("xyz", [math.pi, 0.1, 0.4])
    poses = []
    for _ in range(n):
        tilt = Rotation.from_rotvec(rng.uniform(-max_tilt, max_tilt, 3))
        R = (tilt * base).as_matrix()
        poses.append(make_transform(R, Q_PIVOT - R @ T_TIP))
    return poses


def test_pivot_recovers_tcp_exactly() -> None:
    rng = np.random.default_rng(40)
    res = tcp_from_pivot(_pivot_poses(rng, 12, math.radians(30.0)))
    np.testing.assert_allclose(res.t_flange_tip, T_TIP, atol=1e-12)
    np.testing.assert_allclose(res.p_pivot, Q_PIVOT, atol=1e-12)
    assert res.rms_residual < 1e-12
    assert 10.0 < res.max_rotation_deg < 180.0


def test_pivot_with_noise_is_close() -> None:
    rng = np.random.default_rng(41)
    sigma = 20e-6  # [m] flange position noise
    poses = _pivot_poses(rng, 20, math.radians(30.0))
    for T in poses:
        T[:3, 3] += rng.normal(0.0, sigma, 3)
    res = tcp_from_pivot(poses)
    assert np.linalg.norm(res.t_flange_tip - T_TIP) < 10 * sigma
    assert np.linalg.norm(res.p_pivot - Q_PIVOT) < 10 * sigma
    assert 0.5 * sigma < res.rms_residual < 3 * sigma


def test_pivot_degenerate_input_raises() -> None:
    rng = np.random.default_rng(42)
    with pytest.raises(GeometryError, match="at least 3"):
        tcp_from_pivot(_pivot_poses(rng, 2, math.radians(30.0)))
    with pytest.raises(GeometryError, match=r"rotation [0-9.]+°, at least 10°"):
        tcp_from_pivot(_pivot_poses(rng, 10, math.radians(2.0)))
    # 40° about a single axis: the tip component along that axis is not observable.
    single_axis = []
    for a in np.radians([0.0, 20.0, 40.0]):
        R = rot_z(a)
        single_axis.append(make_transform(R, Q_PIVOT - R @ T_TIP))
    with pytest.raises(GeometryError, match="ill-conditioned"):
        tcp_from_pivot(single_axis)
    poses = _pivot_poses(rng, 5, math.radians(30.0))
    poses[3] = poses[3].copy()
    poses[3][1, 1] = np.nan
    with pytest.raises(GeometryError, match=r"T_list_B_F\[3\]"):
        tcp_from_pivot(poses)


def test_fit_321_with_the_minimum_is_frame_from_321() -> None:
    rng = np.random.default_rng(3)
    T = make_transform(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    P = np.array([_apply(T, p) for p in ([0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.3, 0.0])])
    L = np.array([_apply(T, p) for p in ([0.0, -0.05, -0.1], [0.3, -0.05, -0.1])])
    q = _apply(T, [-0.02, 0.1, -0.1])
    fit = fit_321(P, L, q)
    np.testing.assert_allclose(fit.T, frame_from_321(P, L, q), atol=1e-12)
    assert fit.plane_rms < 1e-12 and fit.line_rms < 1e-12


def test_fit_321_measures_how_far_the_points_are_off() -> None:
    """Residuals computed by hand: one corner of a square lifted by e leaves ±e/4 on each of
    the four points; the middle one of three line points off by e leaves −e/3, 2e/3, −e/3."""
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 1e-4]], dtype=float)
    L = np.array([[0, -0.1, -0.5], [0.5, -0.1, -0.5 + 1e-4], [1, -0.1, -0.5]], dtype=float)
    fit = fit_321(P, L, [-0.1, 0.5, -0.5])
    assert fit.plane_rms == pytest.approx(0.25e-4, rel=1e-3)
    assert fit.line_rms == pytest.approx(np.sqrt(6 / 27) * 1e-4, rel=1e-3)


def test_fit_321_refuses_too_few_points() -> None:
    with pytest.raises(GeometryError, match="N >= 3"):
        fit_321(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(GeometryError, match="N >= 2"):
        fit_321(np.eye(3), np.zeros((1, 3)), np.zeros(3))
    with pytest.raises(GeometryError, match="collinear"):
        fit_321([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 0], [1, 1, 0]], [0, 0, 0])
