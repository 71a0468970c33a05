"""Derive the tracker's noise parameters from a published record of a fixed model.

The paper's C-Track data analysis gives, for the robot end-effector held still, the
peak-to-peak spread of 100 frames and of the RMS values (equation 5) of its 10 blocks of 10,
per axis of the tracker. This module inverts that record into the parameters of
`engine.tracker.noise.NoiseModel`, in three steps:

1. Expected ranges: for white noise of σ the mean range of 100 samples is ``a_w·σ`` and of 10
   block means ``b_w·σ``; for a first-order Gauss–Markov drift of σ sampled at the frame
   rate, ``a_d·σ`` and ``b_d·σ`` (seeded Monte Carlo; RMS ≈ mean far from zero).
2. Per axis, the two published figures give the white and the drift variance at the TCP,
   adding in quadrature: ``raw² = a_w² v_w + a_d² v_d`` and ``blk² = b_w² v_w + b_d² v_d``.
3. The drift moves every target alike, so it reaches the TCP unchanged; the white part is
   mapped back to one target through the linearised registration of the model (its
   Jacobian by finite differences), with the noise's range scaling.

The result is a calibration, and `dpc reproduce noise` checks it end to end through the whole
simulated chain (visibility, per-target noise, registration, equation 5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.errors import GeometryError
from engine.geometry import register


@dataclass(frozen=True)
class NoiseFit:
    """Derived parameters [m] (at the reference distance for the white part)."""

    sigma_target: NDArray[np.float64]  # (3,) white σ of one target in C: x, y lateral; z depth
    drift_sigma: NDArray[np.float64]  # (3,) common drift σ in C
    tcp_white: NDArray[np.float64]  # (3,) white σ of the TCP (the intermediate step)


def expected_ranges(
    n_frames: int, block: int, phi: float, *, samples: int = 20_000, seed: int = 0
) -> tuple[float, float, float, float]:
    """Mean ranges (a_w, b_w, a_d, b_d) of unit white noise and of a unit AR(1) with
    coefficient ``phi``: over ``n_frames`` samples, and over their block means."""
    rng = np.random.default_rng(seed)
    white = rng.normal(size=(samples, n_frames))
    drift = np.empty_like(white)
    x = rng.normal(size=samples)
    gain = np.sqrt(1 - phi * phi)
    for i in range(n_frames):
        drift[:, i] = x
        x = phi * x + gain * rng.normal(size=samples)
    out = []
    for V in (white, drift):
        blocks = V[:, : n_frames // block * block].reshape(samples, -1, block).mean(axis=2)
        out += [float(np.ptp(V, axis=1).mean()), float(np.ptp(blocks, axis=1).mean())]
    a_w, b_w, a_d, b_d = out
    return a_w, b_w, a_d, b_d


def tcp_jacobian(
    points_model: NDArray[np.float64],
    T_C_M: NDArray[np.float64],
    p_M: NDArray[np.float64],
    h: float = 1e-7,
) -> NDArray[np.float64]:
    """(3, N, 3) derivative of the registered point ``p_M`` (in C) with respect to each
    measured target coordinate in C, at the noise-free measurement."""
    meas = points_model @ T_C_M[:3, :3].T + T_C_M[:3, 3]
    J = np.empty((3, len(points_model), 3))
    for i in range(len(points_model)):
        for k in range(3):
            up, down = meas.copy(), meas.copy()
            up[i, k] += h
            down[i, k] -= h
            Tu = register(points_model, up).T_meas_model
            Td = register(points_model, down).T_meas_model
            J[:, i, k] = ((Tu[:3, :3] - Td[:3, :3]) @ p_M + Tu[:3, 3] - Td[:3, 3]) / (2 * h)
    return J


def fit_noise(
    raw_ptp: NDArray[np.float64],
    block_ptp: NDArray[np.float64],
    *,
    points_model: NDArray[np.float64],
    T_C_M: NDArray[np.float64],
    p_M: NDArray[np.float64],
    reference_distance: float,
    rate: float,
    drift_tau: float,
    n_frames: int = 100,
    block: int = 10,
) -> NoiseFit:
    """Noise parameters that reproduce a record of ``n_frames`` frames of a fixed model.

    Args:
        raw_ptp: (3,) peak-to-peak of the raw record at ``p_M``, per axis of C [m].
        block_ptp: (3,) peak-to-peak of the block RMS values [m].
        points_model: (N, 3) the model's targets in its frame [m] (all visible).
        T_C_M: Pose of the model in C during the record.
        p_M: The point whose position was recorded, in the model frame (for the paper's
            record, the centroid of the targets: where the C-Track puts a model's frame).
        reference_distance: Range at which the per-target σ are given [m].
        rate: Frame rate [Hz]. drift_tau: Drift correlation time [s].

    Raises:
        GeometryError: The figures cannot come from white noise plus drift (a negative
            variance), e.g. a block spread larger than the raw spread allows.
    """
    a_w, b_w, a_d, b_d = expected_ranges(n_frames, block, float(np.exp(-1 / (rate * drift_tau))))
    A = np.array([[a_w**2, a_d**2], [b_w**2, b_d**2]])
    v = np.array(
        [np.linalg.solve(A, [r * r, b * b]) for r, b in zip(raw_ptp, block_ptp, strict=True)]
    )
    if np.any(v < 0):
        raise GeometryError(
            f"noise record not reproducible by white noise plus drift: "
            f"variances {v.tolist()} (white, drift per axis)"
        )
    v_white, v_drift = v[:, 0], v[:, 1]
    # Per-target variance at the reference distance: s² · [r, r, r²]² with r = range / ref.
    J = tcp_jacobian(points_model, T_C_M, p_M)
    meas = points_model @ T_C_M[:3, :3].T + T_C_M[:3, 3]
    r = meas[:, 2] / reference_distance
    scale2 = np.column_stack([r**2, r**2, r**4])  # (N, 3)
    M = np.einsum("kia,ia->ka", J * J, scale2)  # TCP variance k per unit target variance a
    s2 = np.linalg.solve(M, v_white)
    if np.any(s2 < 0):
        raise GeometryError(
            f"per-target variances {s2.tolist()} negative: the model's geometry "
            f"cannot produce the recorded anisotropy"
        )
    return NoiseFit(np.sqrt(s2), np.sqrt(v_drift), np.sqrt(v_white))
