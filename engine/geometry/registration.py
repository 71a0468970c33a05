"""Rigid registration of a tracked target model: the SVD best fit (Kabsch, Arun, Umeyama)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgesdd

from engine.errors import GeometryError
from engine.geometry.transforms import _BOTTOM_ROW, Array

COINCIDENT_RTOL = 1e-9  # RMS spread below this × (1 m + |centroid|) means coincident  [-]
COLLINEAR_RTOL = 1e-6  # second principal spread below this × the first means collinear  [-]


@dataclass(frozen=True)
class Registration:
    """Best-fit pose of a target model and the quality of the fit; its arrays are read-only.

    Attributes:
        T_meas_model: Pose of the model frame in the measurement frame (4x4).
        rms_residual: RMS of ``residuals`` [m], the quality figure of the fit.
        residuals: Distance of each measured target from its fitted model target [m], (N,).
        n_points: Number of targets N.
    """

    T_meas_model: Array
    rms_residual: float
    residuals: Array
    n_points: int


def _as_points(x: ArrayLike, name: str) -> Array:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise GeometryError(f"{name} must have shape (N, 3), got shape {a.shape}")
    return a


def _check_finite(a: Array, name: str) -> None:
    if not np.isfinite(a).all():
        raise GeometryError(f"{name} must be finite, got {a.tolist()} (NaN or inf not allowed)")


def _check_spread(A: Array, centroid: list[float], name: str) -> None:
    """Raise GeometryError unless the centred points ``A`` span at least a plane.

    The test uses the invariants of the scatter matrix ``M = A^T A`` (eigenvalues λ1 ≥ λ2 ≥ λ3):
    ``tr M ≈ λ1`` and ``e2 = Σ principal 2x2 minors ≈ λ1 λ2`` up to a factor 3 each, so
    ``sqrt(e2) / tr M`` estimates ``s2 / s1``, the ratio of the principal spreads, without an
    eigen decomposition.
    """
    (m11, m12, m13), (_, m22, m23), (_, _, m33) = (A.T @ A).tolist()
    tr = m11 + m22 + m33
    spread = math.sqrt(tr / A.shape[0])  # RMS distance from the centroid  [m]
    if spread <= COINCIDENT_RTOL * (1.0 + max(map(abs, centroid))):
        raise GeometryError(
            f"{name} are coincident: RMS spread {spread:.3g} m about the centroid; "
            f"the targets must be spread out"
        )
    e2 = m11 * m22 - m12 * m12 + m11 * m33 - m13 * m13 + m22 * m33 - m23 * m23
    ratio = math.sqrt(max(e2, 0.0)) / tr
    if ratio < COLLINEAR_RTOL:
        raise GeometryError(
            f"{name} are collinear: spread across the line is {ratio:.3g} of the spread along "
            f"it, at least {COLLINEAR_RTOL:g} is required (3 or more non-collinear targets)"
        )


def register(points_model: ArrayLike, points_measured: ArrayLike) -> Registration:
    """Best-fit rigid transform ``T`` minimising ``Σ |T · p_model_i - p_meas_i|²``.

    Both point sets are centred, the rotation comes from the SVD of their 3x3 cross-covariance
    and the determinant is corrected so that a reflection is never returned (``det R = +1``):
    a mirrored measurement gives the best proper rotation and a large residual.

    Degenerate sets make the cross-covariance (nearly) rank 1 or zero, so its singular values
    screen every call cheaply; only a suspicious set gets the full spread test, which names the
    offending point set.

    Args:
        points_model: Target coordinates in the model frame [m], (N, 3), N ≥ 3.
        points_measured: The same targets, in the same order, as measured [m], (N, 3).

    Raises:
        GeometryError: Fewer than 3 points, mismatched shapes, NaN or inf, or model or measured
            points that are coincident or collinear.
    """
    P = _as_points(points_model, "points_model")
    Q = _as_points(points_measured, "points_measured")
    if P.shape != Q.shape:
        raise GeometryError(
            f"points_model and points_measured must have the same shape, got {P.shape} and "
            f"{Q.shape}"
        )
    n = P.shape[0]
    if n < 3:
        raise GeometryError(f"registration needs at least 3 points, got {n}")
    c_model = P.sum(axis=0) / n
    c_meas = Q.sum(axis=0) / n
    cm, cq = c_model.tolist(), c_meas.tolist()
    if not math.isfinite(sum(cm) + sum(cq)):  # NaN and inf reach the centroids
        _check_finite(P, "points_model")
        _check_finite(Q, "points_measured")
        raise GeometryError(f"point coordinates overflow: centroids {cm} and {cq} m")
    A = P - c_model
    B = Q - c_meas
    # LAPACK directly: numpy's svd wrapper costs 4x more than the 3x3 decomposition itself.
    U, S, Vt, _info = dgesdd(A.T @ B)  # A^T B = Σ a_i b_iᵀ = U S Vᵀ
    s1, s2, _ = S.tolist()  # ≈ λ of A^T A: the squared principal spreads
    scale = COINCIDENT_RTOL * (1.0 + max(map(abs, cm)))
    if s2 < COLLINEAR_RTOL**2 * s1 or s1 <= n * scale * scale:
        _check_spread(A, cm, "points_model")
        _check_spread(B, cq, "points_measured")
    R = Vt.T @ U.T
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    if a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0.0:
        Vt[2] = -Vt[2]  # R = V diag(1, 1, -1) Uᵀ: the best proper rotation
        R = Vt.T @ U.T
    D = A @ R.T - B
    d2 = (D * D).sum(axis=1)
    residuals = np.sqrt(d2)
    residuals.flags.writeable = False
    T = np.empty((4, 4))
    T[:3, :3] = R
    T[:3, 3] = c_meas - R @ c_model
    T[3] = _BOTTOM_ROW
    T.flags.writeable = False
    rms = math.sqrt(float(d2.sum()) / n)
    return Registration(T_meas_model=T, rms_residual=rms, residuals=residuals, n_points=n)


class MaskedFit:
    """`register_masked` for one mask, its model side (weights, centroids, centred targets)
    computed once: a tracker fits the same targets of the same models frame after frame.

    Args:
        points_model: (M, N, 3) model coordinates, padded to a common N [m].
        mask: (M, N) booleans: which targets take part.
    """

    def __init__(self, points_model: Array, mask: NDArray[np.bool_]) -> None:
        w = mask.astype(np.float64)[..., None]  # (M, N, 1)
        self.w = w
        self.n = w.sum(axis=1)  # (M, 1)
        self.c_model = (w * points_model).sum(axis=1) / self.n
        self.A = (points_model - self.c_model[:, None]) * w
        self.A_T = self.A.swapaxes(1, 2)
        self.c_model_col = self.c_model[..., None]
        self._n = self.n[:, 0]
        self._n_list: list[float] = self._n.tolist()
        self._T = np.zeros((len(mask), 4, 4))  # a template: the bottom rows
        self._T[:, 3, 3] = 1.0

    def fit(self, points_measured: Array) -> tuple[Array, Array, Array]:
        """The fits to ``points_measured`` (M, N, 3), zero where not selected:
        ``T_meas_model`` (M, 4, 4), RMS residuals (M,) [m], line spreads (M,) [m]."""
        # Reductions by their ufuncs: ndarray.sum's Python wrapper costs more than the sum.
        c_meas = np.add.reduce(points_measured, axis=1) / self.n
        B = (points_measured - c_meas[:, None]) * self.w
        H = self.A_T @ B
        R = np.empty(H.shape)
        s2 = []
        for k in range(len(H)):  # LAPACK per 3x3 beats numpy's batched svd at these sizes
            U, S, Vt, _ = dgesdd(H[k])
            s2.append(S.item(1))
            Rk = Vt.T.dot(U.T)  # ndarray.dot: cheaper than @ for one small product
            (a, b, c), (d, e, f), (g, h, i) = Rk.tolist()
            if a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0.0:
                # the best proper rotation: V diag(1, 1, -1) Uᵀ
                Vt[2] = -Vt[2]
                Rk = Vt.T.dot(U.T)
            R[k] = Rk
        D = self.A @ R.swapaxes(1, 2) - B  # zero rows where not selected
        rms = np.sqrt(np.add.reduce(D * D, axis=(1, 2)) / self._n)
        T = self._T.copy()
        T[:, :3, :3] = R
        T[:, :3, 3] = c_meas - (R @ self.c_model_col)[..., 0]
        spread = [math.sqrt(max(s, 0.0) / n) for s, n in zip(s2, self._n_list, strict=True)]
        return T, rms, np.array(spread)


def register_masked(
    points_model: Array, points_measured: Array, mask: NDArray[np.bool_]
) -> tuple[Array, Array, Array]:
    """Registration of several models at once, each on the targets its mask selects.

    The same SVD fit as `register`, batched for the tracker's hot path: one call per frame for
    every model (`MaskedFit` keeps the model side for the next frames). The caller guarantees
    finite inputs and at least three non-collinear selected targets per model (the tracker
    declares a model lost below four).

    Args:
        points_model: (M, N, 3) model coordinates, padded to a common N.
        points_measured: (M, N, 3) measured coordinates (any finite value where not selected).
        mask: (M, N) booleans: which targets take part.

    Returns:
        ``T_meas_model`` (M, 4, 4), the RMS residual of each fit (M,) [m], and the RMS
        distance of each model's selected targets from their best-fit line (M,) [m], from the
        singular values of the fit (small: the rotation about that line is undetermined).
    """
    return MaskedFit(points_model, mask).fit(np.where(mask[..., None], points_measured, 0.0))


def tre_factor(points_model: ArrayLike, p: ArrayLike) -> float:
    """How much a rigid fit magnifies target noise at the point ``p`` (model coordinates).

    Fitzpatrick, West & Maurer (1998): for N targets with isotropic localisation error FLE,
    ``<TRE²(p)> = <FLE²>/N · (1 + 1/3 Σ_k d_k²/f_k²)``, with d_k the distance of p from the
    k-th principal axis of the target set and f_k the RMS distance of the targets from it.
    Returns ``sqrt(1 + 1/3 Σ d_k²/f_k²)``: 1 at the centroid, growing with the lever arm.
    """
    P = _as_points(points_model, "points_model")
    q = np.asarray(p, dtype=np.float64) - P.mean(axis=0)
    Q = P - P.mean(axis=0)
    _, axes = np.linalg.eigh(Q.T @ Q)
    total = 0.0
    for k in range(3):
        u = axes[:, k]
        d2 = q @ q - (q @ u) ** 2
        f2 = float(np.mean((Q * Q).sum(axis=1) - (Q @ u) ** 2))
        total += d2 / f2
    return math.sqrt(1.0 + total / 3.0)
