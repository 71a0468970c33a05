"""Homogeneous transforms, FANUC XYZWPR conversion and the SO(3) exponential and logarithm."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import GeometryError

Array = NDArray[np.float64]

WPR_SINGULAR_COS = 1e-9  # |cos P| below which P = ±90° is the WPR singularity  [-]
_SERIES_ANGLE = 1e-6  # [rad] below which exp/log use their Taylor series
_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])


# --- input validation (shared by the geometry package) ----------------------------------------


def _as_array(x: ArrayLike, shape: tuple[int, ...], name: str) -> Array:
    """``x`` as a float64 array of ``shape``; GeometryError if malformed or not finite."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        raise GeometryError(f"{name} must have shape {shape}, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise GeometryError(f"{name} must be finite, got {a.tolist()} (NaN or inf not allowed)")
    return a


def _as_float(x: float, name: str) -> float:
    """Return ``x`` as a float; raise GeometryError for NaN or inf."""
    v = float(x)
    if not math.isfinite(v):
        raise GeometryError(f"{name} must be finite, got {v} (NaN or inf not allowed)")
    return v


def _wrap(a: float) -> float:
    """Map an ``atan2`` result from [-π, π] to (-π, π]."""
    return math.pi if a <= -math.pi else a


# --- homogeneous transforms -------------------------------------------------------------------


def make_transform(R: ArrayLike, p: ArrayLike) -> Array:
    """Build the 4x4 transform with rotation ``R`` (3x3) and translation ``p`` (3,) [m]."""
    T = np.empty((4, 4))
    T[:3, :3] = _as_array(R, (3, 3), "R")
    T[:3, 3] = _as_array(p, (3,), "p")
    T[3] = _BOTTOM_ROW
    return T


def check_transform(T: ArrayLike, name: str = "pose", *, tol: float = 1e-6) -> Array:
    """``T`` as a rigid 4x4 transform, or GeometryError saying what is wrong with it.

    Checks the shape, finiteness, the bottom row and that the rotation is proper and
    orthonormal to ``tol``.
    """
    a = _as_array(T, (4, 4), name)
    if np.abs(a[3] - _BOTTOM_ROW).max() > tol:
        raise GeometryError(f"{name}: bottom row must be [0, 0, 0, 1], got {a[3].tolist()}")
    R = a[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > tol or np.linalg.det(R) < 0:
        raise GeometryError(
            f"{name}: rotation must be orthonormal with det +1 "
            f"(|RᵀR − I| = {err:.2g}, det = {np.linalg.det(R):.3f})"
        )
    return a


def invert_transform(T: ArrayLike) -> Array:
    """Invert a rigid transform with ``R^T``: ``invert_transform(T_a_b)`` is ``T_b_a``."""
    T = _as_array(T, (4, 4), "T")
    Rt = T[:3, :3].T
    Ti = np.empty((4, 4))
    Ti[:3, :3] = Rt
    Ti[:3, 3] = -(Rt @ T[:3, 3])
    Ti[3] = _BOTTOM_ROW
    return Ti


def rot_x(a: float) -> Array:
    """Rotation by ``a`` [rad] about the x axis."""
    a = _as_float(a, "a")
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> Array:
    """Rotation by ``a`` [rad] about the y axis."""
    a = _as_float(a, "a")
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> Array:
    """Rotation by ``a`` [rad] about the z axis."""
    a = _as_float(a, "a")
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --- FANUC W, P, R ----------------------------------------------------------------------------


def _wpr_to_matrix(w: float, p: float, r: float) -> Array:
    """``Rz(r) · Ry(p) · Rx(w)`` written out, without input checks."""
    cw, sw = math.cos(w), math.sin(w)
    cp, sp = math.cos(p), math.sin(p)
    cr, sr = math.cos(r), math.sin(r)
    return np.array(
        [
            [cr * cp, cr * sp * sw - sr * cw, cr * sp * cw + sr * sw],
            [sr * cp, sr * sp * sw + cr * cw, sr * sp * cw - cr * sw],
            [-sp, cp * sw, cp * cw],
        ]
    )


def _matrix_to_wpr(R: Array) -> tuple[float, float, float]:
    """W, P, R [rad] of a rotation matrix, without input checks (see ``matrix_to_wpr``)."""
    (r11, r12, r13), (r21, r22, r23), (r31, _, _) = R.tolist()
    cos_p = math.hypot(r11, r21)
    p = math.atan2(-r31, cos_p)
    r = math.atan2(r21, r11) if cos_p >= WPR_SINGULAR_COS else 0.0
    # W from the second row of Rz(r)^T · R = Ry(p) · Rx(w), which is [0, cos w, -sin w].
    cr, sr = math.cos(r), math.sin(r)
    w = math.atan2(sr * r13 - cr * r23, cr * r22 - sr * r12)
    return _wrap(w), p, _wrap(r)


def wpr_to_matrix(w: float, p: float, r: float) -> Array:
    """FANUC orientation ``R = Rz(r) · Ry(p) · Rx(w)``: about fixed X, then Y, then Z [rad]."""
    return _wpr_to_matrix(_as_float(w, "w"), _as_float(p, "p"), _as_float(r, "r"))


def matrix_to_wpr(R: ArrayLike) -> tuple[float, float, float]:
    """FANUC W, P, R [rad] of a rotation matrix, each in (-π, π] (P in [-π/2, π/2]).

    Craig's solution (paper eq. 14): ``P = atan2(-r31, sqrt(r11² + r21²))`` and
    ``R = atan2(r21, r11)`` (the division by cos P in eq. 14 drops out since cos P > 0).
    W is taken from ``Rz(R)^T · R = Ry(P) · Rx(W)`` rather than from ``atan2(r32, r33)``: the
    two agree for a rotation matrix, but this form stays accurate close to P = ±90°.

    At the singularity ``|cos P| < WPR_SINGULAR_COS`` (P = ±90°) only ``W ∓ R`` is defined;
    the answer is then ``R = 0`` with the whole remaining rotation in W, as a FANUC pendant
    shows it: ``Ry(-90°) · Rx(180°)`` gives W, P, R = 180°, -90°, 0°. Outside that band the
    angles reproduce the matrix to rounding error; inside it, to within ``2 |cos P|`` (≤ 2e-9).

    Args:
        R: Proper rotation matrix (3x3); orthonormality is not checked.
    """
    return _matrix_to_wpr(_as_array(R, (3, 3), "R"))


def pose_from_xyzwpr(v: ArrayLike) -> Array:
    """Transform from ``v = [x, y, z [m], w, p, r [rad]]`` (FANUC XYZWPR in SI units)."""
    v = _as_array(v, (6,), "xyzwpr")
    w, p, r = v[3:].tolist()
    T = np.empty((4, 4))
    T[:3, :3] = _wpr_to_matrix(w, p, r)
    T[:3, 3] = v[:3]
    T[3] = _BOTTOM_ROW
    return T


def xyzwpr_from_pose(T: ArrayLike) -> Array:
    """``[x, y, z [m], w, p, r [rad]]`` of a transform; W, P, R as in ``matrix_to_wpr``."""
    T = _as_array(T, (4, 4), "T")
    v = np.empty(6)
    v[:3] = T[:3, 3]
    v[3:] = _matrix_to_wpr(T[:3, :3])
    return v


def pose_from_xyzwpr_mmdeg(v: ArrayLike) -> Array:
    """Transform from operator units ``[x, y, z [mm], w, p, r [deg]]``, as a pendant shows it."""
    v = _as_array(v, (6,), "xyzwpr_mmdeg")
    si = np.empty(6)
    si[:3] = v[:3] * 1e-3
    si[3:] = np.radians(v[3:])
    return pose_from_xyzwpr(si)


def xyzwpr_mmdeg_from_pose(T: ArrayLike) -> Array:
    """Operator units ``[x, y, z [mm], w, p, r [deg]]`` of a transform [m]."""
    v = xyzwpr_from_pose(T)
    v[:3] *= 1e3
    v[3:] = np.degrees(v[3:])
    return v


# --- SO(3) ------------------------------------------------------------------------------------


def _angle_terms(R: Array) -> tuple[float, float, float, float, float]:
    """``(vx, vy, vz, sin θ, cos θ)`` with ``v = vee(R - R^T) / 2 = sin θ · axis``."""
    (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = R.tolist()
    vx, vy, vz = 0.5 * (r32 - r23), 0.5 * (r13 - r31), 0.5 * (r21 - r12)
    return vx, vy, vz, math.sqrt(vx * vx + vy * vy + vz * vz), 0.5 * (r11 + r22 + r33 - 1.0)


def rotation_angle(R: ArrayLike) -> float:
    """Geodesic angle [rad] in [0, π] of a rotation, ``atan2(sin θ, cos θ)``: exact near 0 and π."""
    _, _, _, s, c = _angle_terms(_as_array(R, (3, 3), "R"))
    return math.atan2(s, c)


def exp_so3(w_vec: ArrayLike) -> Array:
    """Rotation matrix of the rotation vector ``w_vec`` (axis · angle [rad]), by Rodrigues."""
    x, y, z = _as_array(w_vec, (3,), "w_vec").tolist()
    return _exp_so3(x, y, z)


def _exp_so3(x: float, y: float, z: float) -> Array:
    """`exp_so3` of the finite rotation vector ``(x, y, z)`` [rad] (the interpolator's path)."""
    th2 = x * x + y * y + z * z
    th = math.sqrt(th2)
    if th < _SERIES_ANGLE:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        a = math.sin(th) / th
        b = 2.0 * (math.sin(0.5 * th) / th) ** 2  # (1 - cos θ) / θ², free of cancellation
    return np.array(
        [
            [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


def log_so3(R: ArrayLike) -> Array:
    """Rotation vector (axis · angle, angle in [0, π] [rad]) of a rotation matrix.

    Below 90° the axis comes from the skew part ``(R - R^T) / 2 = sin θ [axis]×``; above, where
    sin θ vanishes towards π, from the symmetric part ``(R + R^T) / 2 - cos θ I =
    (1 - cos θ) axis axisᵀ``, with the sign taken from the skew part. At exactly π both signs
    are the same rotation and either may be returned.
    """
    R = _as_array(R, (3, 3), "R")
    vx, vy, vz, s, c = _angle_terms(R)
    th = math.atan2(s, c)
    if th < _SERIES_ANGLE:
        return np.array([vx, vy, vz]) * (1.0 + th * th / 6.0)  # θ / sin θ
    if c >= 0.0:
        return np.array([vx, vy, vz]) * (th / s)
    S = 0.5 * (R + R.T)
    S[np.diag_indices(3)] -= c
    axis = S[:, int(np.argmax(np.diag(S)))]
    axis = axis / math.sqrt(float(axis @ axis))
    if axis[0] * vx + axis[1] * vy + axis[2] * vz < 0.0:
        axis = -axis
    return axis * th
