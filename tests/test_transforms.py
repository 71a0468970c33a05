"""Tests of engine.geometry.transforms against scipy, hand values and the robots.md test vectors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from engine.errors import GeometryError
from engine.geometry import (
    exp_so3,
    invert_transform,
    log_so3,
    make_transform,
    matrix_to_wpr,
    pose_from_xyzwpr,
    pose_from_xyzwpr_mmdeg,
    rot_x,
    rot_y,
    rot_z,
    rotation_angle,
    wpr_to_matrix,
    xyzwpr_from_pose,
    xyzwpr_mmdeg_from_pose,
)
from engine.geometry.transforms import WPR_SINGULAR_COS


def _random_wpr(rng: np.random.Generator, n: int) -> np.ndarray:
    """W, R uniform in (-π, π), P uniform in (-π/2, π/2) away from the singularity."""
    w = rng.uniform(-math.pi, math.pi, n)
    p = rng.uniform(-0.499 * math.pi, 0.499 * math.pi, n)
    r = rng.uniform(-math.pi, math.pi, n)
    return np.column_stack([w, p, r])


def _wrapped_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2.0 * math.pi))


def test_elementary_rotations_match_scipy() -> None:
    for a in np.linspace(-3.0, 3.0, 7):
        for axis, rot in (("x", rot_x), ("y", rot_y), ("z", rot_z)):
            np.testing.assert_allclose(rot(a), Rotation.from_euler(axis, a).as_matrix(), atol=1e-15)


def test_make_and_invert_transform() -> None:
    rng = np.random.default_rng(1)
    R = Rotation.random(random_state=rng).as_matrix()
    p = rng.normal(size=3)
    T = make_transform(R, p)
    np.testing.assert_array_equal(T[:3, :3], R)
    np.testing.assert_array_equal(T[:3, 3], p)
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(invert_transform(T), np.linalg.inv(T), atol=1e-14)
    np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-14)


def test_scipy_extrinsic_xyz_is_rz_ry_rx() -> None:
    """Lowercase "xyz" in scipy means fixed axes: R = Rz(r) · Ry(p) · Rx(w), FANUC's order."""
    rng = np.random.default_rng(2)
    for w, p, r in _random_wpr(rng, 50):
        ref = Rotation.from_euler("xyz", [w, p, r]).as_matrix()
        np.testing.assert_allclose(rot_z(r) @ rot_y(p) @ rot_x(w), ref, atol=1e-14)
        np.testing.assert_allclose(wpr_to_matrix(w, p, r), ref, atol=1e-14)


def test_matrix_to_wpr_matches_scipy() -> None:
    rng = np.random.default_rng(3)
    for R in Rotation.random(200, random_state=rng).as_matrix():
        np.testing.assert_allclose(
            matrix_to_wpr(R), Rotation.from_matrix(R).as_euler("xyz"), atol=1e-12
        )


def test_wpr_round_trips() -> None:
    rng = np.random.default_rng(4)
    for wpr in _random_wpr(rng, 1000):
        np.testing.assert_allclose(matrix_to_wpr(wpr_to_matrix(*wpr)), wpr, atol=1e-10)
    for R in Rotation.random(1000, random_state=rng).as_matrix():
        np.testing.assert_allclose(wpr_to_matrix(*matrix_to_wpr(R)), R, atol=1e-14)


def test_wpr_near_singularity_reproduces_the_matrix() -> None:
    """Exact down to |cos P| = WPR_SINGULAR_COS; inside it R = 0 costs at most 2 |cos P|."""
    rng = np.random.default_rng(5)
    for eps in (1e-4, 1e-6, 1e-8, 2e-9):
        for sign in (1.0, -1.0):
            w, r = rng.uniform(-math.pi, math.pi, 2)
            R = wpr_to_matrix(w, sign * (math.pi / 2 - eps), r)
            np.testing.assert_allclose(wpr_to_matrix(*matrix_to_wpr(R)), R, atol=1e-15)
    for eps in (5e-10, 1e-12):
        R = wpr_to_matrix(0.3, math.pi / 2 - eps, -1.2)
        wpr = matrix_to_wpr(R)
        assert wpr[2] == 0.0
        np.testing.assert_allclose(wpr_to_matrix(*wpr), R, atol=2.0 * WPR_SINGULAR_COS)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_wpr_at_singularity_puts_everything_in_w(sign: float) -> None:
    rng = np.random.default_rng(6)
    for w, r in rng.uniform(-math.pi, math.pi, (50, 2)):
        R = wpr_to_matrix(w, sign * math.pi / 2, r)
        w_out, p_out, r_out = matrix_to_wpr(R)
        assert r_out == 0.0
        assert p_out == pytest.approx(sign * math.pi / 2, abs=1e-12)
        # At P = +90° only W - R is defined, at P = -90° only W + R.
        assert _wrapped_diff(w_out, w - sign * r) < 1e-12
        np.testing.assert_allclose(wpr_to_matrix(w_out, p_out, r_out), R, atol=1e-15)


def test_fanuc_test_vectors() -> None:
    """robots.md: the all-zero LR Mate pose has the faceplate at Ry(-90°)·Rx(180°)."""
    w, p, r = np.degrees(matrix_to_wpr(rot_y(-math.pi / 2) @ rot_x(math.pi)))
    assert (w, p, r) == pytest.approx((180.0, -90.0, 0.0), abs=1e-12)
    assert np.degrees(matrix_to_wpr(rot_x(math.pi))) == pytest.approx([180.0, 0.0, 0.0])
    # The LR Mate vector at J = 30, 20, -10, 40, -50, 60 (W, P, R = 137.981, 21.855, 99.615)
    # needs forward kinematics and is tested with the robot model, not here.


def test_wpr_range_is_half_open() -> None:
    """Results lie in (-π, π]: a half turn is reported as +π, never -π."""
    assert matrix_to_wpr(rot_z(-math.pi))[2] == math.pi
    assert matrix_to_wpr(rot_x(-math.pi))[0] == math.pi
    rng = np.random.default_rng(7)
    for R in Rotation.random(500, random_state=rng).as_matrix():
        assert all(-math.pi < a <= math.pi for a in matrix_to_wpr(R))


def test_xyzwpr_round_trip_and_operator_units() -> None:
    rng = np.random.default_rng(8)
    for wpr in _random_wpr(rng, 100):
        v = np.concatenate([rng.uniform(-2.0, 2.0, 3), wpr])
        T = pose_from_xyzwpr(v)
        np.testing.assert_allclose(T[:3, :3], wpr_to_matrix(*wpr), atol=1e-15)
        np.testing.assert_allclose(xyzwpr_from_pose(T), v, atol=1e-10)
    T = pose_from_xyzwpr_mmdeg([475.0, 0.0, 375.0, 180.0, -90.0, 0.0])
    np.testing.assert_allclose(T[:3, 3], [0.475, 0.0, 0.375], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], rot_y(-math.pi / 2) @ rot_x(math.pi), atol=1e-15)
    np.testing.assert_allclose(
        xyzwpr_mmdeg_from_pose(T), [475.0, 0.0, 375.0, 180.0, -90.0, 0.0], atol=1e-10
    )


def test_rotation_angle_and_exp_match_scipy() -> None:
    rng = np.random.default_rng(9)
    for rotvec in Rotation.random(200, random_state=rng).as_rotvec():
        R = Rotation.from_rotvec(rotvec).as_matrix()
        np.testing.assert_allclose(exp_so3(rotvec), R, atol=1e-14)
        assert rotation_angle(R) == pytest.approx(np.linalg.norm(rotvec), abs=1e-12)
        np.testing.assert_allclose(log_so3(R), rotvec, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-14, 1e-10, 1e-7, 1e-5, 0.5, 3.0, math.pi - 1e-6])
def test_exp_log_small_and_large_angles(angle: float) -> None:
    rng = np.random.default_rng(10)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rotvec = angle * axis
    R = exp_so3(rotvec)
    np.testing.assert_allclose(R, Rotation.from_rotvec(rotvec).as_matrix(), atol=1e-15)
    assert rotation_angle(R) == pytest.approx(angle, rel=1e-9, abs=1e-16)
    np.testing.assert_allclose(log_so3(R), rotvec, rtol=1e-9, atol=1e-15)


def test_log_at_half_turn() -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = exp_so3(math.pi * axis)
        w = log_so3(R)
        assert rotation_angle(R) == pytest.approx(math.pi, abs=1e-12)
        assert np.linalg.norm(w) == pytest.approx(math.pi, abs=1e-12)
        assert abs(w @ axis) == pytest.approx(math.pi, abs=1e-10)  # ±axis: the same rotation
        np.testing.assert_allclose(exp_so3(w), R, atol=1e-14)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: wpr_to_matrix(math.nan, 0.0, 0.0), "finite"),
        (lambda: rot_x(math.inf), "finite"),
        (lambda: matrix_to_wpr(np.full((3, 3), np.nan)), "finite"),
        (lambda: matrix_to_wpr(np.eye(4)), "shape"),
        (lambda: make_transform(np.eye(3), [0.0, 0.0]), "shape"),
        (lambda: invert_transform(np.eye(3)), "shape"),
        (lambda: pose_from_xyzwpr([0.0, 0.0, 0.0, 0.0, math.inf, 0.0]), "finite"),
        (lambda: pose_from_xyzwpr_mmdeg([0.0] * 5), "shape"),
        (lambda: xyzwpr_from_pose(np.full((4, 4), np.inf)), "finite"),
        (lambda: exp_so3([0.0, np.nan, 0.0]), "finite"),
        (lambda: log_so3(np.eye(2)), "shape"),
        (lambda: rotation_angle(np.full((3, 3), np.nan)), "finite"),
    ],
)
def test_bad_input_raises_geometry_error(call, match: str) -> None:
    with pytest.raises(GeometryError, match=match):
        call()
