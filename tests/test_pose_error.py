"""Tests of engine.geometry.pose_error: hand-computed errors and the identities eq. 6-14 imply."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from engine.errors import GeometryError
from engine.geometry import (
    apply_pose_error,
    desired_tool_pose,
    make_transform,
    matrix_to_wpr,
    pose_error,
    rot_x,
    rot_y,
    rot_z,
    wpr_to_matrix,
)
from engine.geometry.pose_error import _apply_pose_error

ONE_DEG = math.radians(1.0)


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    return make_transform(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-2, 2, 3))


def test_desired_tool_pose_is_eq6_composition() -> None:
    T_C_W = make_transform(rot_z(math.pi / 2), [1.0, 0.0, 0.0])
    T_W_Tdes = make_transform(np.eye(3), [0.1, 0.0, 0.0])
    T_C_Tdes = desired_tool_pose(T_C_W, T_W_Tdes)
    # 0.1 m along the workpiece x axis, which is the tracker's y axis.
    np.testing.assert_allclose(T_C_Tdes[:3, 3], [1.0, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(T_C_Tdes[:3, :3], rot_z(math.pi / 2), atol=1e-15)
    rng = np.random.default_rng(20)
    A, B = _random_pose(rng), _random_pose(rng)
    np.testing.assert_allclose(desired_tool_pose(A, B), A @ B, atol=1e-15)


def test_pure_translation_in_rotated_user_frame() -> None:
    R_C_U = rot_z(math.pi / 2)  # the user x axis is the tracker's y axis
    T_act = make_transform(wpr_to_matrix(0.3, -0.2, 1.1), [0.5, 0.2, 0.1])
    T_des = T_act.copy()
    T_des[:3, 3] += [0.0, 1e-3, 0.0]  # 1 mm along tracker y
    np.testing.assert_allclose(
        pose_error(T_act, T_des, R_C_U), [1e-3, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-15
    )


@pytest.mark.parametrize(("rot", "index"), [(rot_x, 3), (rot_y, 4), (rot_z, 5)])
def test_one_degree_about_a_user_axis(rot, index: int) -> None:
    """A 1° rotation about a user-frame axis is that W, P or R, whatever the tool orientation."""
    R_C_U = wpr_to_matrix(*np.radians([10.0, 20.0, 30.0]))
    expected = np.zeros(6)
    expected[index] = ONE_DEG
    rng = np.random.default_rng(21)
    for _ in range(20):
        T_act = _random_pose(rng)
        T_des = T_act.copy()
        T_des[:3, :3] = R_C_U @ rot(ONE_DEG) @ R_C_U.T @ T_act[:3, :3]
        np.testing.assert_allclose(pose_error(T_act, T_des, R_C_U), expected, atol=1e-14)


def test_zero_error_when_actual_is_desired() -> None:
    rng = np.random.default_rng(22)
    for _ in range(20):
        T = _random_pose(rng)
        R_C_U = Rotation.random(random_state=rng).as_matrix()
        np.testing.assert_allclose(pose_error(T, T, R_C_U), np.zeros(6), atol=1e-15)


def test_apply_pose_error_inverts_pose_error() -> None:
    rng = np.random.default_rng(23)
    for _ in range(200):
        T_act, T_des = _random_pose(rng), _random_pose(rng)
        R_C_U = Rotation.random(random_state=rng).as_matrix()
        error = pose_error(T_act, T_des, R_C_U)
        np.testing.assert_allclose(apply_pose_error(T_act, error, R_C_U), T_des, atol=1e-12)
    for _ in range(200):
        T_act = _random_pose(rng)
        R_C_U = Rotation.random(random_state=rng).as_matrix()
        error = np.concatenate([rng.normal(0, 1e-3, 3), rng.normal(0, 1e-2, 3)])
        T_des = apply_pose_error(T_act, error, R_C_U)
        np.testing.assert_allclose(pose_error(T_act, T_des, R_C_U), error, atol=1e-13)


def test_an_error_in_the_user_frame_itself_skips_only_the_identity() -> None:
    """The controller's DPM offsets are applied in U itself (no R_C_U, `_apply_pose_error`
    with None): bit for bit what the identity frame gives."""
    rng = np.random.default_rng(25)
    for _ in range(500):
        T_act = _random_pose(rng)
        error = np.concatenate([rng.normal(0, 1e-3, 3), rng.normal(0, 1e-2, 3)])
        np.testing.assert_array_equal(
            _apply_pose_error(T_act, error, None), apply_pose_error(T_act, error, np.eye(3))
        )


def test_matches_the_literal_equations() -> None:
    """eq. 7-14 written out with matrix inverses, as in the paper."""
    rng = np.random.default_rng(24)
    for _ in range(50):
        T_act, T_des = _random_pose(rng), _random_pose(rng)
        T_des[:3, :3] = T_act[:3, :3] @ Rotation.from_rotvec(rng.normal(0, 0.05, 3)).as_matrix()
        R_C_U = Rotation.random(random_state=rng).as_matrix()
        p_err = np.linalg.inv(R_C_U) @ (T_des[:3, 3] - T_act[:3, 3])  # eq. 7, 8
        R_Tact_Tdes = np.linalg.inv(T_act[:3, :3]) @ T_des[:3, :3]  # eq. 9
        R_U_Tact = np.linalg.inv(R_C_U) @ T_act[:3, :3]  # eq. 11
        R_err = R_U_Tact @ R_Tact_Tdes @ np.linalg.inv(R_U_Tact)  # eq. 13
        r31, r11, r21, r32, r33 = R_err[2, 0], R_err[0, 0], R_err[1, 0], R_err[2, 1], R_err[2, 2]
        beta = math.atan2(-r31, math.hypot(r11, r21))  # eq. 14
        gamma = math.atan2(r21 / math.cos(beta), r11 / math.cos(beta))
        alpha = math.atan2(r32 / math.cos(beta), r33 / math.cos(beta))
        expected = np.concatenate([p_err, [alpha, beta, gamma]])
        np.testing.assert_allclose(pose_error(T_act, T_des, R_C_U), expected, atol=1e-12)
        # eq. 10: the error rotation brings the actual tool onto the desired one, in U.
        np.testing.assert_allclose(
            wpr_to_matrix(*matrix_to_wpr(R_err)) @ R_U_Tact, R_C_U.T @ T_des[:3, :3], atol=1e-12
        )


def test_error_does_not_depend_on_the_tracker_pose() -> None:
    """Moving the tracker (all three inputs seen from a new frame) leaves the error unchanged."""
    rng = np.random.default_rng(25)
    for _ in range(20):
        T_act, T_des, G = _random_pose(rng), _random_pose(rng), _random_pose(rng)
        R_C_U = Rotation.random(random_state=rng).as_matrix()
        np.testing.assert_allclose(
            pose_error(G @ T_act, G @ T_des, G[:3, :3] @ R_C_U),
            pose_error(T_act, T_des, R_C_U),
            atol=1e-12,
        )


def test_bad_input_raises_geometry_error() -> None:
    T = np.eye(4)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(GeometryError, match="T_C_Tact"):
        pose_error(bad, T, np.eye(3))
    with pytest.raises(GeometryError, match="T_C_Tdes"):
        pose_error(T, np.full((4, 4), np.inf), np.eye(3))
    with pytest.raises(GeometryError, match="R_C_U"):
        pose_error(T, T, np.eye(4))
    with pytest.raises(GeometryError, match="error"):
        apply_pose_error(T, [0.0, 0.0, 0.0, np.nan, 0.0, 0.0], np.eye(3))
    with pytest.raises(GeometryError, match="T_W_Tdes"):
        desired_tool_pose(T, rot_x(0.1))
