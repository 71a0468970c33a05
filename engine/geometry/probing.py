"""Frames and tool centre points from probed points: three-point, 3-2-1 and pivoting."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from engine.errors import GeometryError
from engine.geometry.transforms import _BOTTOM_ROW, Array, _as_array

MIN_SEPARATION = 1e-9  # [m] probed points closer than this are coincident
MIN_PROBE_ANGLE_DEG = 1.0  # [deg] smallest angle between two probed directions
MIN_PIVOT_ROTATION_DEG = 10.0  # [deg] smallest allowed largest rotation between pivot poses
MAX_PIVOT_CONDITION = 1e3  # [-] largest condition number of the pivot least-squares system


def _frame(x: Array, y: Array, z: Array, origin: Array) -> Array:
    T = np.empty((4, 4))
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    T[3] = _BOTTOM_ROW
    return T


def _direction(a: Array, b: Array, what: str) -> tuple[Array, float]:
    """Unit vector from ``a`` to ``b`` and the distance; raise if the points coincide."""
    v = b - a
    length = float(np.linalg.norm(v))
    if length < MIN_SEPARATION:
        raise GeometryError(
            f"{what} coincide: {length:.3g} m apart, at least {MIN_SEPARATION:g} m is required"
        )
    return v / length, length


def _angle_deg(u: Array, v: Array) -> float:
    """Angle [deg] between two unit vectors, in [0, 180]."""
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(u, v))), float(u @ v)))


def _check_not_collinear(u: Array, v: Array, what: str) -> None:
    angle = _angle_deg(u, v)
    if min(angle, 180.0 - angle) < MIN_PROBE_ANGLE_DEG:
        raise GeometryError(
            f"{what} are (nearly) collinear: the directions are {angle:.4g}° apart, at least "
            f"{MIN_PROBE_ANGLE_DEG:g}° from 0° and 180° is required"
        )


def frame_from_three_points(p_origin: ArrayLike, p_x: ArrayLike, p_y: ArrayLike) -> Array:
    """FANUC three-point frame: the pose of the probed frame in the points' frame.

    ``x = normalise(P_X - P_O)``, ``z = normalise(x × (P_Y - P_O))``, ``y = z × x``,
    origin ``P_O``. ``P_Y`` is any point of the XY plane on the +Y side.

    Raises:
        GeometryError: Points that coincide or are within 1° of collinear, or NaN/inf.
    """
    o = _as_array(p_origin, (3,), "p_origin")
    x, _ = _direction(o, _as_array(p_x, (3,), "p_x"), "p_origin and p_x")
    v, _ = _direction(o, _as_array(p_y, (3,), "p_y"), "p_origin and p_y")
    _check_not_collinear(x, v, "p_origin, p_x and p_y")
    z = np.cross(x, v)
    z /= np.linalg.norm(z)
    return _frame(x, np.cross(z, x), z, o)


def frame_from_321(plane_pts: ArrayLike, line_pts: ArrayLike, point: ArrayLike) -> Array:
    """3-2-1 alignment: a plane (3 points), a line (2 points), a point (1), as on a CMM.

    Convention:

    - z is the plane normal, ``normalise((P1 - P0) × (P2 - P0))``: list the plane points
      counter-clockwise as seen from the +Z side;
    - x is the direction from ``line_pts[0]`` to ``line_pts[1]``, projected into the plane;
    - ``y = z × x``;
    - the origin is the intersection of three mutually perpendicular planes: the probed plane
      (z = 0), the plane through the line perpendicular to the probed plane (y = 0) and the
      plane through ``point`` perpendicular to x (x = 0). The line and the point therefore
      need not lie on the probed plane (a side face and an end face of a part).

    Raises:
        GeometryError: Plane points that coincide or are nearly collinear, line points that
            coincide, a line within 1° of the plane normal, or NaN/inf.
    """
    P = _as_array(plane_pts, (3, 3), "plane_pts")
    L = _as_array(line_pts, (2, 3), "line_pts")
    q = _as_array(point, (3,), "point")
    u, _ = _direction(P[0], P[1], "plane_pts[0] and plane_pts[1]")
    v, _ = _direction(P[0], P[2], "plane_pts[0] and plane_pts[2]")
    _check_not_collinear(u, v, "plane_pts")
    z = np.cross(u, v)
    z /= np.linalg.norm(z)
    d, _ = _direction(L[0], L[1], "line_pts[0] and line_pts[1]")
    tilt = _angle_deg(d, z)
    if min(tilt, 180.0 - tilt) < MIN_PROBE_ANGLE_DEG:
        raise GeometryError(
            f"line_pts are (nearly) along the plane normal: {tilt:.4g}° from it, at least "
            f"{MIN_PROBE_ANGLE_DEG:g}° is required"
        )
    x = d - (d @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    origin = (x @ q) * x + (y @ L[0]) * y + (z @ P.mean(axis=0)) * z
    return _frame(x, y, z, origin)


@dataclass(frozen=True)
class PivotResult:
    """Tool centre point found by pivoting.

    Attributes:
        t_flange_tip: Tool tip in the flange frame F [m], (3,).
        p_pivot: Pivot point in the base frame B [m], (3,).
        rms_residual: RMS distance of the per-pose tip positions from the pivot point [m].
        max_rotation_deg: Largest relative rotation between any two poses [deg].
    """

    t_flange_tip: Array
    p_pivot: Array
    rms_residual: float
    max_rotation_deg: float


def tcp_from_pivot(T_list_B_F: Sequence[ArrayLike]) -> PivotResult:
    """Tool tip and pivot point from flange poses taken with the tip held on one point.

    Solves ``[R_i  -I] [t; q] = -p_i`` in the least-squares sense for all poses ``T_B_F_i =
    (R_i, p_i)``: ``t`` is the tip in the flange frame, ``q`` the pivot point in the base frame.

    Raises:
        GeometryError: Fewer than 3 poses, a largest relative rotation below 10°, rotations
            about a single axis only (condition number above ``MAX_PIVOT_CONDITION``), NaN/inf.
    """
    n = len(T_list_B_F)
    if n < 3:
        raise GeometryError(f"pivoting needs at least 3 flange poses, got {n}")
    T = np.stack([_as_array(Ti, (4, 4), f"T_list_B_F[{i}]") for i, Ti in enumerate(T_list_B_F)])
    R, p = T[:, :3, :3], T[:, :3, 3]
    # trace(R_i^T R_j) = Σ R_i * R_j gives every pairwise relative angle at once.
    cos = np.clip((np.einsum("iab,jab->ij", R, R) - 1.0) * 0.5, -1.0, 1.0)
    max_rotation_deg = math.degrees(float(np.arccos(cos.min())))
    if max_rotation_deg < MIN_PIVOT_ROTATION_DEG:
        raise GeometryError(
            f"pivot poses rotate too little: largest relative rotation {max_rotation_deg:.3g}°, "
            f"at least {MIN_PIVOT_ROTATION_DEG:g}° is required"
        )
    A = np.empty((n, 3, 6))
    A[:, :, :3] = R
    A[:, :, 3:] = -np.eye(3)
    x, _, _, s = np.linalg.lstsq(A.reshape(3 * n, 6), -p.reshape(3 * n), rcond=None)
    condition = float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf
    if condition > MAX_PIVOT_CONDITION:
        raise GeometryError(
            f"pivot system is ill-conditioned: condition number {condition:.3g}, at most "
            f"{MAX_PIVOT_CONDITION:g} is allowed; rotate the tool about two different axes"
        )
    t, q = x[:3], x[3:]
    tips = R @ t + p - q  # per-pose tip position minus the pivot point, (n, 3)
    rms = math.sqrt(float(np.einsum("ij,ij->", tips, tips)) / n)
    return PivotResult(
        t_flange_tip=np.asarray(t, dtype=np.float64),
        p_pivot=np.asarray(q, dtype=np.float64),
        rms_residual=rms,
        max_rotation_deg=max_rotation_deg,
    )


@dataclass(frozen=True)
class Fit321:
    """A 3-2-1 frame from more points than it needs, with how well they lie.

    Attributes:
        T: The frame (`frame_from_321`'s convention) in the points' frame.
        plane_rms: RMS distance of the plane points from their best-fit plane [m].
        line_rms: RMS distance of the line points from their best-fit line [m].
    """

    T: Array
    plane_rms: float
    line_rms: float


def fit_321(plane_pts: ArrayLike, line_pts: ArrayLike, point: ArrayLike) -> Fit321:
    """3-2-1 alignment by least squares: a plane through three or more points (its normal
    oriented as `frame_from_321` orients three: counter-clockwise from +Z for the first
    three), a line through two or more, a point; with exactly 3, 2, 1 points the frame is
    `frame_from_321`'s and the residuals are zero.

    Raises:
        GeometryError: What `frame_from_321` refuses; fewer than 3 plane or 2 line points.
    """
    P = np.asarray(plane_pts, dtype=np.float64)
    L = np.asarray(line_pts, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise GeometryError(f"plane_pts must be (N, 3) with N >= 3, got shape {P.shape}")
    if L.ndim != 2 or L.shape[1] != 3 or len(L) < 2:
        raise GeometryError(f"line_pts must be (N, 3) with N >= 2, got shape {L.shape}")
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(L))):
        raise GeometryError("probed points must be finite (NaN or inf found)")
    T3 = frame_from_321(P[:3], L[[0, -1]], point)  # checks the geometry, orients the normal
    c = P.mean(axis=0)
    _, _, Vt = np.linalg.svd(P - c)
    n = Vt[2] if Vt[2] @ T3[:3, 2] > 0 else -Vt[2]
    plane_rms = math.sqrt(float(np.mean(((P - c) @ n) ** 2)))
    # The line: its points' principal direction, in the plane, in the sense first → last.
    cl = L.mean(axis=0)
    _, _, Wt = np.linalg.svd(L - cl)
    d = Wt[0] if Wt[0] @ (L[-1] - L[0]) > 0 else -Wt[0]
    off_line = (L - cl) - np.outer((L - cl) @ d, d)
    line_rms = math.sqrt(float(np.mean(np.sum(off_line**2, axis=1))))
    x = d - (d @ n) * n
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    q = _as_array(point, (3,), "point")
    origin = (x @ q) * x + (y @ cl) * y + (n @ c) * n
    return Fit321(_frame(x, y, n, origin), plane_rms, line_rms)
