"""The paper's tool pose error in the robot user frame (equations 6-14) and its inverse."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from engine.geometry.transforms import (
    _BOTTOM_ROW,
    Array,
    _as_array,
    _matrix_to_wpr,
    _wpr_to_matrix,
)


def desired_tool_pose(T_C_W: ArrayLike, T_W_Tdes: ArrayLike) -> Array:
    """Desired tool pose in the tracker frame, ``T_C_Tdes = T_C_W · T_W_Tdes`` (eq. 6).

    Args:
        T_C_W: Workpiece pose measured by the tracker (changes when the workpiece moves).
        T_W_Tdes: Desired tool pose on the workpiece, from its CAD model.
    """
    return _as_array(T_C_W, (4, 4), "T_C_W") @ _as_array(T_W_Tdes, (4, 4), "T_W_Tdes")


def pose_error(T_C_Tact: ArrayLike, T_C_Tdes: ArrayLike, R_C_U: ArrayLike) -> Array:
    """Pose error ``[x, y, z [m], w, p, r [rad]]`` of the tool, in the user frame U.

    Steps, with the paper's equation numbers:

    - eq. 7: ``p_err_C = p_C_Tdes - p_C_Tact`` (position error in the tracker frame C);
    - eq. 8: ``p_err_U = R_C_U^T · p_err_C`` (the same vector in user-frame axes);
    - eq. 9: ``R_Tact_Tdes = R_C_Tact^T · R_C_Tdes``;
    - eq. 11: ``R_U_Tact = R_C_U^T · R_C_Tact``;
    - eq. 12: ``R_U_Tdes = R_U_Tact · R_Tact_Tdes`` (= ``R_C_U^T · R_C_Tdes``);
    - eq. 10, 13: ``R_err = Rz(r) Ry(p) Rx(w) = R_U_Tact · R_Tact_Tdes · R_U_Tact^T``
      ``= R_U_Tdes · R_U_Tact^T``, the rotation about the user-frame X, then Y, then Z axes
      that brings the actual tool frame onto the desired one (``R_U_Tdes = R_err · R_U_Tact``);
      it is computed in the last form, which needs no eq. 9 product;
    - eq. 14: ``w, p, r = matrix_to_wpr(R_err)``.

    ``apply_pose_error`` is the inverse: applying the error to the actual pose gives the desired
    pose.

    Args:
        T_C_Tact: Actual tool pose measured by the tracker.
        T_C_Tdes: Desired tool pose (``desired_tool_pose``).
        R_C_U: Orientation of the robot user frame in the tracker frame (3x3).

    Returns:
        The error as a (6,) array: position [m] along the user-frame axes, then W, P, R [rad],
        each in (-π, π].
    """
    T_act = _as_array(T_C_Tact, (4, 4), "T_C_Tact")
    T_des = _as_array(T_C_Tdes, (4, 4), "T_C_Tdes")
    R_U_C = _as_array(R_C_U, (3, 3), "R_C_U").T
    error = np.empty(6)
    error[:3] = R_U_C @ (T_des[:3, 3] - T_act[:3, 3])  # eq. 7, 8
    R_U_Tact = R_U_C @ T_act[:3, :3]  # eq. 11
    R_U_Tdes = R_U_C @ T_des[:3, :3]  # eq. 12
    error[3:] = _matrix_to_wpr(R_U_Tdes @ R_U_Tact.T)  # eq. 13, 14
    return error


def apply_pose_error(T_C_Tact: ArrayLike, error: ArrayLike, R_C_U: ArrayLike) -> Array:
    """Apply a user-frame pose error to the actual tool pose: the inverse of ``pose_error``.

    ``p_C_Tdes = p_C_Tact + R_C_U · p_err_U`` and ``R_C_Tdes = R_C_U · R_err · R_U_Tact`` with
    ``R_err = Rz(r) Ry(p) Rx(w)``: the offset translates the tool along the user-frame axes
    and rotates it about user-frame axes through the tool point, as a DPM offset does. So
    ``apply_pose_error(T_act, pose_error(T_act, T_des, R_C_U), R_C_U) == T_des``.

    Args:
        T_C_Tact: Actual tool pose in the tracker frame.
        error: ``[x, y, z [m], w, p, r [rad]]`` in the user frame.
        R_C_U: Orientation of the robot user frame in the tracker frame (3x3).

    Returns:
        ``T_C_Tdes``, the tool pose the error points to.
    """
    return _apply_pose_error(
        _as_array(T_C_Tact, (4, 4), "T_C_Tact"),
        _as_array(error, (6,), "error"),
        _as_array(R_C_U, (3, 3), "R_C_U"),
    )


def _apply_pose_error(T_act: Array, e: Array, R_C_U: Array | None) -> Array:
    """`apply_pose_error` of arrays already checked (the controller's hot path); ``None`` for
    ``R_C_U`` when the pose is given in U itself (the identity's products skipped)."""
    w, p, r = e[3:].tolist()
    T_des = np.empty((4, 4))
    T_des[3] = _BOTTOM_ROW
    if R_C_U is None:
        T_des[:3, :3] = _wpr_to_matrix(w, p, r).dot(T_act[:3, :3])
        T_des[:3, 3] = T_act[:3, 3] + e[:3]
        return T_des
    R_U_Tact = R_C_U.T @ T_act[:3, :3]
    T_des[:3, :3] = R_C_U @ (_wpr_to_matrix(w, p, r) @ R_U_Tact)
    T_des[:3, 3] = T_act[:3, 3] + R_C_U @ e[:3]
    return T_des
