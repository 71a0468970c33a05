"""The paper's RMS filter (equation 5), exactly as published.

``V_RMS = sgn(V_i) · sqrt(Σ V_i² / N)``, per component of the six-component pose vector
(X, Y, Z, W, P, R) over the last N measurements. The sign is taken from the most recent
measurement ``V_N`` (the equation leaves the index of ``sgn`` open; for a component that keeps
its sign over the window every choice agrees). It equals the mean when the component is far
from zero compared with its noise; near zero, or for an angle that wraps at ±180°, it does not.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import InputError


def rms_value(samples: ArrayLike) -> NDArray[np.float64]:
    """RMS value of N measurements of a vector (equation 5).

    Args:
        samples: (N, K) array, one row per measurement (K = 6 for a pose vector).

    Returns:
        (K,) the signed RMS value of each component.
    """
    V = np.asarray(samples, dtype=np.float64)
    if V.ndim != 2 or V.shape[0] < 1:
        raise InputError(f"rms_value needs an (N, K) array with N >= 1, got shape {V.shape}")
    if not np.all(np.isfinite(V)):
        raise InputError("rms_value: measurements must be finite (NaN or inf found)")
    return np.sign(V[-1]) * np.sqrt(np.mean(V * V, axis=0))
