"""How much noisier a model's pose gets when some of its targets are hidden.

The cell's one-frame noise floor (``frame_sigma``) is measured with every target of the tool
seen. A pose registered from fewer scatters more: in position at the TCP as Fitzpatrick's
target registration error says (`engine.geometry.tre_factor`: FLE²/N · (1 + 1/3 Σ d²/f²)),
in rotation as the inverse square root of the set's smallest moment about its centroid. For
four of the eight tool targets the simulated cells measure 1.3–5.2 times the floor per axis,
and this ratio predicts 1.8–4.8 for the same sets (the largest of the two, for every axis).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.geometry import tre_factor


def _smallest_moment(points: NDArray[np.float64]) -> float:
    q = points - points.mean(axis=0)
    inertia = np.eye(3) * float((q * q).sum()) - q.T @ q
    return float(np.linalg.eigvalsh(inertia)[0])


def noise_ratio(
    points_C: NDArray[np.float64], full: NDArray[np.intp], seen: NDArray[np.intp], p_C: NDArray
) -> float:
    """How many times noisier a pose from targets ``seen`` is than from ``full`` (indices
    into ``points_C``, the targets measured in C), at the point ``p_C`` (the TCP): the larger
    of the position's and the rotation's ratio; at least 1."""
    P = np.asarray(points_C, dtype=np.float64)
    if len(seen) >= len(full):
        return 1.0
    position = np.sqrt(len(full) / len(seen)) * tre_factor(P[seen], p_C) / tre_factor(P[full], p_C)
    rotation = np.sqrt(_smallest_moment(P[full]) / _smallest_moment(P[seen]))
    return float(max(position, rotation, 1.0))
