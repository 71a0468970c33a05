"""The simulated TriCal: three orthogonal dial indicators reading the true tool displacement.

Independent of the tracker: it reads the simulation's ground truth, quantised to the
indicators' 0.001 mm resolution, as the paper's verification device does.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.errors import RobotError

RESOLUTION = 1e-6  # [m], 0.001 mm dial indicators
TRAVEL = 6.35e-3  # [m] each way: a 12.7 mm (0.5 in) indicator zeroed at mid-travel


class TriCal:
    """Three indicators along the axes of a frame ``R_B_I`` (World to indicators)."""

    def __init__(self, R_B_I: NDArray[np.float64] | None = None) -> None:
        self.R_B_I = np.eye(3) if R_B_I is None else np.asarray(R_B_I, dtype=np.float64)
        self._zero_B: NDArray[np.float64] | None = None

    @property
    def zeroed(self) -> bool:
        return self._zero_B is not None

    def zero(self, p_B: NDArray[np.float64]) -> None:
        """Set the indicators to zero with the tool's sphere centre at ``p_B`` (World, m)."""
        p = np.asarray(p_B, dtype=np.float64)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise RobotError(f"TriCal zero: position must be 3 finite numbers [m], got {p_B!r}")
        self._zero_B = p.copy()

    def read(self, p_B: NDArray[np.float64]) -> NDArray[np.float64]:
        """Readings E_x, E_y, E_z [m], quantised to 0.001 mm.

        Raises:
            RobotError: Not zeroed yet, or a plunger beyond its travel (the tool is away).
        """
        if self._zero_B is None:
            raise RobotError("TriCal is not zeroed: zero it at the reference pose first")
        p = np.asarray(p_B, dtype=np.float64)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise RobotError(f"TriCal read: position must be 3 finite numbers [m], got {p_B!r}")
        d = self.R_B_I.T @ (p - self._zero_B)
        if np.any(np.abs(d) > TRAVEL):
            raise RobotError(
                f"TriCal out of travel: displacement {np.round(d * 1e3, 3)} mm, "
                f"travel ±{TRAVEL * 1e3} mm"
            )
        return np.round(d / RESOLUTION) * RESOLUTION
