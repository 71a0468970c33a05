"""Rolling windows of what a live display plots: the error of every frame, the loop's estimates
with the corrections sent, and the trail of the TCP."""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import NDArray

WINDOW = 20.0  # [s] of simulation time a plot shows
TRAIL_POINTS = 600  # TCP positions kept (about 20 s at 29 Hz)


class Ring:
    """A fixed-size buffer of rows (time, values): appended to on the simulation's thread,
    copied out in order on any other."""

    def __init__(self, size: int, width: int) -> None:
        self._t = np.full(size, np.nan)
        self._v = np.full((size, width), np.nan)
        self._n = 0  # rows written so far
        self._lock = threading.Lock()

    def append(self, t: float, values: NDArray[np.float64]) -> None:
        with self._lock:
            i = self._n % len(self._t)
            self._t[i], self._v[i] = t, values
            self._n += 1

    def arrays(self, since: float = -np.inf) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The rows in time order (those at or after ``since``): times (N,), values (N, W)."""
        with self._lock:
            size, n = len(self._t), self._n
            if n <= size:
                t, v = self._t[:n].copy(), self._v[:n].copy()
            else:
                k = n % size
                t = np.concatenate([self._t[k:], self._t[:k]])
                v = np.concatenate([self._v[k:], self._v[:k]])
        keep = t >= since
        return t[keep], v[keep]


class LiveTrace:
    """What the live plots and the scene's trail show, at the tracker's rate.

    ``frames``: the error of each frame (x, y, z [m], w, p, r [rad]), unfiltered;
    ``estimates``: the loop's estimates, 12 columns (the error, then the correction sent);
    ``trail``: the true TCP in World [m], at each frame.
    """

    def __init__(self, rate: float) -> None:
        size = int(np.ceil(WINDOW * rate)) + 1
        self.frames = Ring(size, 6)
        self.estimates = Ring(size, 12)
        self.trail = Ring(TRAIL_POINTS, 3)
