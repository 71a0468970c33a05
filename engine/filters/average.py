"""A correct average of rigid poses: the mean position and the chordal mean rotation.

Unlike the paper's RMS of the six pose components (equation 5), it does not care where a
component sits: near zero, or an angle near ±180°, average like anywhere else.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import InputError


def average_rotation(Rs: ArrayLike) -> NDArray[np.float64]:
    """Chordal L2 mean of rotations: the rotation nearest (Frobenius) to their arithmetic mean.

    For rotations within a few degrees of each other it equals the geodesic mean to second
    order; it is what a least-squares fit of the same frame measured several times gives.
    """
    R = np.asarray(Rs, dtype=np.float64)
    if R.ndim != 3 or R.shape[1:] != (3, 3) or len(R) == 0:
        raise InputError(f"average_rotation needs (N, 3, 3) rotations, got shape {R.shape}")
    if not np.isfinite(R).all():
        raise InputError("average_rotation: rotations must be finite")
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    if np.linalg.det(U @ Vt) < 0:
        U[:, 2] = -U[:, 2]
    return U @ Vt


def average_poses(Ts: ArrayLike) -> NDArray[np.float64]:
    """Average of N 4x4 poses: mean translation, chordal mean rotation."""
    T = np.asarray(Ts, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) == 0:
        raise InputError(f"average_poses needs (N, 4, 4) poses, got shape {T.shape}")
    out = np.eye(4)
    out[:3, :3] = average_rotation(T[:, :3, :3])
    out[:3, 3] = T[:, :3, 3].mean(axis=0)
    return out
