"""An estimate of a model that does not move (the workpiece during a cycle).

Its rotation is averaged over every frame since it last moved, which removes the rotation
noise that the lever arm to the TCP would magnify; its position is taken in each frame at
the centroid of its targets, where the registration is most precise (the noise of the mean
of the targets), so that the tracker's drift, common to every target of a frame, still
cancels against the tool measured in the same frame. A jump beyond what the noise allows
(the cube was moved) starts the average again.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.filters.average import average_rotation
from engine.geometry import rotation_angle

JUMP_ROT = np.radians(0.1)  # a rotation this far from the running mean: the model moved
JUMP_POS = 0.3e-3  # [m] same for the centroid


class StaticModelFilter:
    """Running estimate of a model at rest.

    Args:
        centroid_M: The centroid of the model's targets, in the model frame [m].
    """

    def __init__(self, centroid_M: NDArray[np.float64]) -> None:
        self.c_M = np.asarray(centroid_M, dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        self._R_sum = np.zeros((3, 3))
        self._n = 0
        self._c_sum = np.zeros(3)

    def update(self, T_C_M: NDArray[np.float64]) -> NDArray[np.float64]:
        """Add a frame's pose; return the estimate ``T_C_M`` for this frame."""
        R, c = T_C_M[:3, :3], T_C_M[:3, :3] @ self.c_M + T_C_M[:3, 3]
        if self._n:
            R_mean = average_rotation(self._R_sum[None] / self._n)
            moved = (
                rotation_angle(R @ R_mean.T) > JUMP_ROT
                or np.linalg.norm(c - self._c_sum / self._n) > JUMP_POS
            )
            if moved:
                self.reset()
        self._R_sum += R
        self._c_sum += c
        self._n += 1
        R_mean = average_rotation(self._R_sum[None] / self._n)
        out = np.eye(4)
        out[:3, :3] = R_mean
        out[:3, 3] = c - R_mean @ self.c_M
        return out

    @property
    def frames(self) -> int:
        return self._n
