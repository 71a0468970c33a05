"""Measurement errors of the simulated optical CMM, in its own frame C (z = depth).

Three parts, each with a physical cause:

- **White noise per target** (image centroiding): lateral σ grows with range, depth σ with
  range² (stereo triangulation: depth is the difference of two bearings over the baseline).
- **Drift common to a frame** (air turbulence, thermal drift of the camera bar): a first-order
  Gauss–Markov process per axis of C. It moves every target alike, so it cancels when one
  model is expressed relative to another (dynamic referencing).
- **A static systematic field** (volumetric accuracy): a smooth function of position with a
  wavelength of the order of the volume, the same at every frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import NoiseSpec


class NoiseModel:
    """Seeded noise generator; one instance per tracker.

    Args:
        spec: Magnitudes; ``spec.seed`` draws the static systematic field of the instrument.
        rng: Draws the white noise and the drift of a run.
    """

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        self.rng = rng
        self._sigma_ref = np.array([*spec.sigma_lateral, spec.sigma_depth])
        self._drift = rng.normal(0.0, 1.0, 3) * spec.drift_sigma  # start in steady state
        self._t_drift: float | None = None
        # Systematic field: for each axis a plane wave along a random direction. It belongs to
        # the instrument, not to a run: drawn from the cell file's noise seed.
        field_rng = np.random.default_rng(spec.seed)
        directions = field_rng.normal(size=(3, 3))
        self._k = (
            2
            * np.pi
            / spec.systematic_wavelength
            * (directions / np.linalg.norm(directions, axis=1, keepdims=True))
        )
        self._phase = field_rng.uniform(0, 2 * np.pi, 3)

    def sigma(self, points_C: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 3) standard deviation of the white noise of targets at ``points_C``."""
        scale = points_C[:, 2:3] * (1.0 / self.spec.reference_distance)
        out = self._sigma_ref * scale  # lateral ∝ range ...
        out[:, 2:] *= scale  # ... depth ∝ range²
        return out

    def systematic(self, points_C: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 3) static error of the measuring volume at ``points_C``."""
        if self.spec.systematic == 0:
            return np.zeros_like(points_C)
        return self.spec.systematic * np.sin(points_C @ self._k.T + self._phase)

    def drift(self, t: float) -> NDArray[np.float64]:
        """The common drift at time ``t`` (the process advances to ``t``; t must not go back)."""
        if self._t_drift is not None and t > self._t_drift:
            phi = math.exp(-(t - self._t_drift) / self.spec.drift_tau)
            self._drift = phi * self._drift + math.sqrt(1 - phi * phi) * self.spec.drift_sigma * (
                self.rng.standard_normal(3)
            )
        self._t_drift = t
        return self._drift

    def site(
        self, points_C: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """What of a measurement depends only on where the targets are: their positions with
        the static error added [m] and the white noise's σ [m], both (N, 3). The tracker keeps
        them while the targets stand still."""
        return points_C + self.systematic(points_C), self.sigma(points_C)

    def measure_site(
        self, biased_C: NDArray[np.float64], sigma: NDArray[np.float64], t: float
    ) -> NDArray[np.float64]:
        """Measured positions in a frame exposed at ``t`` of targets whose `site` is
        ``(biased_C, sigma)``: the white noise is drawn first, then the drift advances."""
        white = self.rng.standard_normal(biased_C.shape) * sigma
        return biased_C + self.drift(t) + white

    def measure(self, points_C: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """Measured positions of targets truly at ``points_C`` in a frame exposed at ``t``."""
        return self.measure_site(*self.site(points_C), t)
