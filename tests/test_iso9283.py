"""Tests of engine.metrology.iso9283 against hand-computed values, identities and Monte Carlo."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from engine.errors import GeometryError, InputError
from engine.geometry import make_transform, pose_from_xyzwpr, rot_x, rot_y, rot_z, wpr_to_matrix
from engine.metrology import (
    ISO_CYCLE_ORDER,
    ISO_CYCLES,
    paper_repeatability,
    pose_characteristics,
)
from engine.metrology import iso9283 as iso

UM = 1e-6  # [m]
MM = 1e-3  # [m]


def _translated(T_c: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Copies of ``T_c`` with ``offsets`` (n, 3) [m] added to the position."""
    T = np.repeat(T_c[None], len(offsets), axis=0)
    T[:, :3, 3] += offsets
    return T


# --- the paper's equations 1-4 ----------------------------------------------------------------


def test_paper_repeatability_hand_computed() -> None:
    E = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 2.0], [1.0, 2.0, 2.0]]) * UM
    # L = 0, 5, 2, 3 µm; L̄ = 10 / 4 = 2.5 µm; deviations −2.5, 2.5, −0.5, 0.5 µm;
    # Σ dev² = 6.25 + 6.25 + 0.25 + 0.25 = 13 µm²; S_L = √(13 / 3) µm; RP = 2.5 + 3 √(13 / 3) µm.
    r = paper_repeatability(E)
    assert r.n == 4
    np.testing.assert_allclose(r.distances, [0.0, 5 * UM, 2 * UM, 3 * UM], rtol=1e-12)
    assert r.l_mean == pytest.approx(2.5 * UM, rel=1e-12)
    assert r.s_l == pytest.approx(math.sqrt(13 / 3) * UM, rel=1e-12)
    assert r.rp == pytest.approx((2.5 + 3 * math.sqrt(13 / 3)) * UM, rel=1e-12)
    assert not r.distances.flags.writeable


def test_paper_repeatability_equal_readings() -> None:
    r = paper_repeatability(np.tile([1.0, 2.0, 2.0], (ISO_CYCLES, 1)) * UM)  # |E| = 3 µm
    assert r.s_l == pytest.approx(0.0, abs=1e-18)
    assert r.rp == pytest.approx(r.l_mean, abs=1e-18)
    assert r.l_mean == pytest.approx(3 * UM, rel=1e-12)


# --- pose accuracy and repeatability ----------------------------------------------------------


def test_position_accuracy_is_mean_offset() -> None:
    rng = np.random.default_rng(3)
    T_c = pose_from_xyzwpr([0.8, -0.2, 0.5, math.pi, 0.1, -0.4])
    offsets = rng.normal(scale=50 * UM, size=(ISO_CYCLES, 3)) + np.array([0.1, -0.2, 0.3]) * MM
    pc = pose_characteristics(_translated(T_c, offsets), T_c)
    np.testing.assert_allclose(pc.ap_xyz, offsets.mean(axis=0), atol=1e-15)
    np.testing.assert_allclose(pc.barycentre, T_c[:3, 3] + offsets.mean(axis=0), atol=1e-15)
    assert pc.ap_p == pytest.approx(float(np.linalg.norm(offsets.mean(axis=0))), rel=1e-9)
    assert pc.n == ISO_CYCLES
    np.testing.assert_allclose(pc.ap_abc, 0.0, atol=1e-12)
    np.testing.assert_allclose(pc.rp_abc, 0.0, atol=1e-12)


def test_position_repeatability_hand_made() -> None:
    T_c = make_transform(np.eye(3), [0.5, 0.0, 0.3])
    bias = np.array([0.5, 0.0, 0.0]) * MM
    spread = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 3.0, 0], [0, -3.0, 0]]) * MM
    # Barycentre = command + bias; l = 1, 1, 3, 3 mm; l̄ = 2 mm; Σ dev² = 4 mm²;
    # S_l = √(4 / 3) mm; RP_l = 2 + 3 · 2 / √3 = 2 + 2√3 mm. AP_p = 0.5 mm.
    pc = pose_characteristics(_translated(T_c, bias + spread), T_c)
    assert pc.ap_p == pytest.approx(0.5 * MM, rel=1e-9)
    assert pc.l_mean == pytest.approx(2 * MM, rel=1e-9)
    assert pc.s_l == pytest.approx(math.sqrt(4 / 3) * MM, rel=1e-9)
    assert pc.rp_l == pytest.approx((2 + 2 * math.sqrt(3)) * MM, rel=1e-9)


@pytest.mark.parametrize(("axis", "rot"), [(0, rot_x), (1, rot_y), (2, rot_z)])
def test_orientation_small_rotations_about_each_axis(
    axis: int, rot: Callable[[float], np.ndarray]
) -> None:
    # With an identity command, W, P, R of Rx(δ), Ry(δ), Rz(δ) are δ about that axis alone.
    deltas = np.radians([0.01, 0.03, -0.02, 0.04])
    T_c = make_transform(np.eye(3), [0.4, 0.1, 0.6])
    T = np.array([make_transform(rot(d), T_c[:3, 3]) for d in deltas])
    pc = pose_characteristics(T, T_c)
    expected_ap = np.zeros(3)
    expected_ap[axis] = np.radians(0.015)  # (0.01 + 0.03 − 0.02 + 0.04) / 4 deg
    expected_rp = np.zeros(3)
    expected_rp[axis] = 3 * np.std(deltas, ddof=1)
    np.testing.assert_allclose(pc.ap_abc, expected_ap, atol=1e-12)
    np.testing.assert_allclose(pc.rp_abc, expected_rp, atol=1e-12)
    assert pc.rp_l == pytest.approx(0.0, abs=1e-15)


def test_orientation_deviations_in_wpr_and_across_180_degrees() -> None:
    rng = np.random.default_rng(5)
    wpr_c = np.array([math.pi, 0.3, -2.0])  # W = 180°: the tool pointing down
    d = rng.normal(scale=np.radians(0.02), size=(ISO_CYCLES, 3))
    T_c = make_transform(wpr_to_matrix(*wpr_c), [0.7, 0.0, 0.2])
    T = np.array([make_transform(wpr_to_matrix(*(wpr_c + dj)), T_c[:3, 3]) for dj in d])
    pc = pose_characteristics(T, T_c)
    np.testing.assert_allclose(pc.ap_abc, d.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(pc.rp_abc, 3 * d.std(axis=0, ddof=1), atol=1e-12)


def test_repeatability_invariant_under_translation() -> None:
    rng = np.random.default_rng(7)
    T_c = pose_from_xyzwpr([0.6, 0.3, 0.4, 0.2, -0.3, 1.0])
    T = _translated(T_c, rng.normal(scale=30 * UM, size=(ISO_CYCLES, 3)))
    shift = np.array([0.1, -0.05, 0.02])  # [m]
    a = pose_characteristics(T, T_c)
    T_shifted = T.copy()
    T_shifted[:, :3, 3] += shift
    b = pose_characteristics(T_shifted, T_c)
    assert b.rp_l == pytest.approx(a.rp_l, rel=1e-9)
    assert b.l_mean == pytest.approx(a.l_mean, rel=1e-9)
    np.testing.assert_allclose(b.ap_xyz, a.ap_xyz + shift, atol=1e-12)


def test_position_repeatability_monte_carlo_matches_maxwell() -> None:
    # For isotropic Gaussian errors σ per axis, |e| is Maxwell (chi-3) distributed: mean
    # 2σ√(2/π), sd σ√(3 − 8/π), so RP = σ(2√(2/π) + 3√(3 − 8/π)) ≈ 3.616σ. Distances from the
    # barycentre of n points have σ√(1 − 1/n) per axis. What is left is the small-sample bias of
    # S_l (E[S] < sd), about −0.6 % at n = 30 (1e5 sets offline), allowed for by 1 %; the
    # scatter of one set's RP (≈ 0.33σ) is allowed for by 4 standard errors of the mean.
    sigma, n, sets = 20 * UM, ISO_CYCLES, 100
    rng = np.random.default_rng(2024)
    T_c = make_transform(np.eye(3), [0.5, 0.2, 0.4])
    rp = np.array(
        [
            pose_characteristics(_translated(T_c, rng.normal(scale=sigma, size=(n, 3))), T_c).rp_l
            for _ in range(sets)
        ]
    )
    maxwell = sigma * (2 * math.sqrt(2 / math.pi) + 3 * math.sqrt(3 - 8 / math.pi))
    expected = math.sqrt(1 - 1 / n) * maxwell
    sem = rp.std(ddof=1) / math.sqrt(sets)
    assert abs(rp.mean() - expected) < 4 * sem + 0.01 * expected
    assert rp.mean() == pytest.approx(maxwell, rel=0.06)  # the population figure, loosely


# --- the test cube ----------------------------------------------------------------------------


def _cube_pose(rng: np.random.Generator) -> np.ndarray:
    return make_transform(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))


def test_cube_centre_coplanar_and_symmetric() -> None:
    T = _cube_pose(np.random.default_rng(11))
    P = iso.cube_positions(T, 0.4)
    assert P.shape == (5, 3)
    np.testing.assert_allclose(P[0], T[:3, 3], atol=1e-15)
    # Coplanar: every triple product of the in-plane vectors from P1 vanishes.
    v = P[1:] - P[0]
    for i, j, k in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        assert abs(float(np.dot(v[i], np.cross(v[j], v[k])))) < 1e-15
    np.testing.assert_allclose(P[1] + P[3], 2 * P[0], atol=1e-15)  # P2 + P4 = 2 P1
    np.testing.assert_allclose(P[2] + P[4], 2 * P[0], atol=1e-15)  # P3 + P5 = 2 P1


def test_cube_points_at_a_tenth_of_the_diagonal_from_the_corners() -> None:
    side, h = 0.5, 0.25
    T = make_transform(np.eye(3), [1.0, -0.5, 0.8])
    corners = np.array([[-h, -h, -h], [h, -h, -h], [h, h, h], [-h, h, h]]) + T[:3, 3]
    # The corners span the diagonal plane through two opposite edges: a side × √2 side rectangle.
    assert np.linalg.norm(corners[1] - corners[0]) == pytest.approx(side)
    assert np.linalg.norm(corners[2] - corners[1]) == pytest.approx(math.sqrt(2) * side)
    P = iso.cube_positions(T, side)
    diagonal = math.sqrt(3) * side
    np.testing.assert_allclose(np.linalg.norm(P[1:] - corners, axis=1), 0.1 * diagonal, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P[1:] - P[0], axis=1), 0.4 * diagonal, rtol=1e-12)


def test_rotated_cube_gives_rotated_points() -> None:
    rng = np.random.default_rng(13)
    T = _cube_pose(rng)
    T_move = _cube_pose(rng)
    P = iso.cube_positions(T, 0.3)
    P_moved = iso.cube_positions(T_move @ T, 0.3)
    np.testing.assert_allclose(P_moved, P @ T_move[:3, :3].T + T_move[:3, 3], atol=1e-14)


def test_iso_cycle_order() -> None:
    assert ISO_CYCLES == 30
    assert [f"P{i + 1}" for i in ISO_CYCLE_ORDER] == ["P1", "P5", "P4", "P3", "P2"]


# --- bad input --------------------------------------------------------------------------------


def test_bad_readings() -> None:
    with pytest.raises(InputError, match=r"shape \(N, 3\), got shape \(4, 2\)"):
        paper_repeatability(np.zeros((4, 2)))
    with pytest.raises(InputError, match=r"at least 2 cycles.*got 1"):
        paper_repeatability(np.zeros((1, 3)))
    bad = np.zeros((4, 3))
    bad[2, 1] = np.nan
    with pytest.raises(InputError, match=r"finite.*cycle 2.*NaN or inf not allowed"):
        paper_repeatability(bad)


def test_bad_poses() -> None:
    T_c = np.eye(4)
    with pytest.raises(InputError, match=r"shape \(N, 4, 4\), got shape \(5, 3, 3\)"):
        pose_characteristics(np.zeros((5, 3, 3)), T_c)
    with pytest.raises(InputError, match=r"at least 2 cycles.*got 1"):
        pose_characteristics(np.eye(4)[None], T_c)
    T = np.repeat(np.eye(4)[None], 3, axis=0)
    T[1, 0, 3] = np.inf
    with pytest.raises(InputError, match=r"finite.*cycle 1.*NaN or inf not allowed"):
        pose_characteristics(T, T_c)
    with pytest.raises(GeometryError, match=r"commanded must have shape \(4, 4\)"):
        pose_characteristics(np.repeat(np.eye(4)[None], 3, axis=0), np.eye(3))
    T = np.repeat(np.eye(4)[None], 3, axis=0)
    T[2, :3, :3] *= 2.0
    with pytest.raises(GeometryError, match=r"attained\[2\].*orthonormal with det \+1"):
        pose_characteristics(T, T_c)


@pytest.mark.parametrize("side", [0.0, -0.1, math.nan, math.inf])
def test_bad_cube_side(side: float) -> None:
    with pytest.raises(InputError, match="side must be a finite length > 0"):
        iso.cube_positions(np.eye(4), side)


def test_bad_cube_pose() -> None:
    with pytest.raises(GeometryError, match="T_B_cube: bottom row must be"):
        iso.cube_positions(np.ones((4, 4)), 0.3)
