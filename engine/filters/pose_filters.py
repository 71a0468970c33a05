"""Streaming filters of a measured pose, one measurement per tracker frame.

Each filter takes the poses of one model as they arrive and answers with its estimate, or
None while it has not enough data. `BlockRms` is the paper's: the RMS value (equation 5) of
each block of N measurements, one estimate per block. `SlidingAverage` answers at every
frame with the proper average of the last N.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from engine.errors import InputError
from engine.filters.average import average_poses
from engine.filters.rms import rms_value
from engine.geometry import pose_from_xyzwpr, xyzwpr_from_pose


class PoseFilter(Protocol):
    """A filter of one model's measured pose."""

    def reset(self) -> None:
        """Forget every measurement (after a lost model, or a new cycle)."""
        ...

    def update(self, T: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Add a measurement; return the current estimate, or None if there is none yet."""
        ...


def _check_length(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"filter length {n!r} invalid; allowed an integer >= 1")
    return n


class BlockRms:
    """The paper's filter: the RMS value of the six pose components over blocks of ``n``
    consecutive measurements (equation 5), one estimate per block."""

    def __init__(self, n: int = 10) -> None:
        self.n = _check_length(n)
        self._block: list[NDArray[np.float64]] = []

    def reset(self) -> None:
        self._block.clear()

    def update(self, T: NDArray[np.float64]) -> NDArray[np.float64] | None:
        self._block.append(xyzwpr_from_pose(T))
        if len(self._block) < self.n:
            return None
        V = np.array(self._block)
        self._block.clear()
        return pose_from_xyzwpr(rms_value(V))


class SlidingAverage:
    """The proper average (`average_poses`) of the last ``n`` measurements, every frame."""

    def __init__(self, n: int = 10) -> None:
        self.n = _check_length(n)
        self._window: deque[NDArray[np.float64]] = deque(maxlen=self.n)

    def reset(self) -> None:
        self._window.clear()

    def update(self, T: NDArray[np.float64]) -> NDArray[np.float64] | None:
        self._window.append(np.asarray(T, dtype=np.float64))
        if len(self._window) < self.n:
            return None
        return average_poses(np.array(self._window))
