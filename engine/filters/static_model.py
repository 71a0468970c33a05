"""An estimate of a model that does not move (the workpiece during a cycle).

Its rotation is averaged over every frame since it last moved, which removes the rotation
noise that the lever arm to the TCP would magnify; its position is taken in each frame at
the centroid of its targets, where the registration is most precise (the noise of the mean
of the targets), so that the tracker's drift, common to every target of a frame, still
cancels against the tool measured in the same frame. A jump beyond what the noise allows
(the cube was moved) starts the average again.

What the noise allows is learnt from the model's own scatter since the last start: a fixed
threshold cannot serve both arms' cells (one frame's workpiece rotation scatters 0.03° at
1.9 m and 0.05° at 2.8 m, with tails past 0.1°), and a threshold inside the noise restarts the
average every few frames and leaves its early, noisy estimate in every error.

A *reference* average (the workpiece as it was averaged while a pose was taught) is held for
as long as the frames agree with it: then the desired pose, computed from the same averaged
rotation that the taught relation was computed with, carries none of the workpiece's rotation
noise. Agreement is a test of the running mean against the reference (3 standard errors of
their difference), not of single frames, so it finds a cube nudged by less than one frame's
noise, given frames enough: its resolution after n frames is 3·rms·√(1/N + 1/n) (on the
M-20iA, 0.06° a frame: 0.04° after 20 frames, 0.02° after 150). Holding the reference assumes
what a fixtured workpiece gives: that it has not moved by less than that resolution since it
was taught. A cycle that must not assume it averages afresh (``reference=None``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.filters.average import average_rotation
from engine.geometry import rotation_angle

# A frame this many RMS deviations from the running mean (rotation angle, centroid distance)
# is a move: for Gaussian noise the RMS of the 3-D deviation is √3 σ, so 5 RMS is 8.7 σ of the
# worst axis, a chance below 1e-15 a frame.
JUMP_RMS = 5.0
# The running mean this many standard errors of its difference from the reference (both
# means' errors, RMS angles) has left it. Tested at every frame, a false departure costs only
# time (the cycle then averages afresh); a missed one costs accuracy: so 3, not 5.
DEPART_RMS = 3.0
LEARN = 5  # frames before the scatter is known; until then only a gross move is detected ...
JUMP_ROT_GROSS = np.radians(0.5)  # ... beyond any frame's noise in this tracker's volume
JUMP_POS_GROSS = 1.0e-3  # [m]
JUMP_ROT_MIN = np.radians(0.005)  # floors, so a noise-free model does not see moves in rounding
JUMP_POS_MIN = 5e-6  # [m]


@dataclass(frozen=True)
class RotationAverage:
    """A model's averaged rotation in C: the mean, the frames, the RMS deviation angle of one
    frame [rad]."""

    R: NDArray[np.float64]
    frames: int
    rms: float

    @property
    def sem(self) -> float:
        """Standard error of the mean rotation [rad] (a bound on every axis)."""
        return self.rms / np.sqrt(self.frames) if self.frames > 1 else float("inf")


class StaticModelFilter:
    """Running estimate of a model at rest.

    Args:
        centroid_M: The centroid of the model's targets, in the model frame [m].
        reference: An earlier average of the same model, held while the frames agree.
    """

    def __init__(self, centroid_M: ArrayLike, reference: RotationAverage | None = None) -> None:
        self.c_M = np.asarray(centroid_M, dtype=np.float64)
        self.reference = reference
        self._held = reference is not None
        self.epoch = 0  # counts the starts and the departures: the estimate's basis changed
        self.reset()

    def reset(self) -> None:
        """Start the average again."""
        self._R_sum = np.zeros((3, 3))
        self._R_mean = np.eye(3)  # the running mean, kept: one SVD a frame
        self._n = 0
        self._c_sum = np.zeros(3)
        self._rot_sq = 0.0  # sums of squared deviations from the running mean
        self._pos_sq = 0.0

    def _rms(self) -> float:
        """RMS deviation angle of one frame from the running mean [rad]."""
        return float(np.sqrt(self._rot_sq / (self._n - 1))) if self._n > 1 else float("inf")

    @property
    def holds_reference(self) -> bool:
        """The frames so far agree with the reference: its rotation is the estimate."""
        return self._held

    def _jumped(self, R: NDArray[np.float64], c: NDArray[np.float64]) -> bool:
        d_rot = rotation_angle(R @ self._R_mean.T)
        d_pos = float(np.linalg.norm(c - self._c_sum / self._n))
        if self._n < LEARN:
            lim_rot, lim_pos = JUMP_ROT_GROSS, JUMP_POS_GROSS
        else:
            m = self._n - 1  # deviations recorded so far
            lim_rot = max(JUMP_ROT_MIN, JUMP_RMS * np.sqrt(self._rot_sq / m))
            lim_pos = max(JUMP_POS_MIN, JUMP_RMS * np.sqrt(self._pos_sq / m))
        if d_rot > lim_rot or d_pos > lim_pos:
            return True
        self._rot_sq += d_rot**2
        self._pos_sq += d_pos**2
        return False

    def _departed(self, ref: RotationAverage) -> bool:
        """The running mean (with this frame) disagrees with the reference."""
        rms = ref.rms if self._n < LEARN else max(ref.rms, self._rms())
        limit = DEPART_RMS * rms * np.sqrt(1 / ref.frames + 1 / self._n)
        return rotation_angle(self._R_mean @ ref.R.T) > max(JUMP_ROT_MIN, limit)

    def update(self, T_C_M: NDArray[np.float64]) -> NDArray[np.float64]:
        """Add a frame's pose; return the estimate ``T_C_M`` for this frame."""
        R, c = T_C_M[:3, :3], T_C_M[:3, :3] @ self.c_M + T_C_M[:3, 3]
        if self._n and self._jumped(R, c):
            self.reset()
            self._held = False
            self.epoch += 1
        self._R_sum += R
        self._c_sum += c
        self._n += 1
        self._R_mean = average_rotation(self._R_sum[None] / self._n)
        if self._held and self.reference is not None and self._departed(self.reference):
            self._held = False
            self.epoch += 1
        R_est = self.reference.R if self._held and self.reference is not None else self._R_mean
        out = np.eye(4)
        out[:3, :3] = R_est
        out[:3, 3] = c - R_est @ self.c_M
        return out

    @property
    def frames(self) -> int:
        return self._n

    def average(self) -> RotationAverage:
        """The average since the last start (not the reference)."""
        return RotationAverage(self._R_mean.copy(), self._n, self._rms())

    def rotation_sem(self) -> float:
        """Standard error of the rotation in use [rad]: 0 while the reference is held (the
        taught relation was computed with it, so its error cancels), else the running
        average's."""
        return 0.0 if self._held else self.average().sem
