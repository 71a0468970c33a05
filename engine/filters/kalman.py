"""A Kalman filter of the remaining pose error that knows the corrections it commanded.

The state is the error left once every commanded correction has taken effect (six
independent axes: x, y, z [m], w, p, r [rad], small angles). A correction moves the state at
once; a measurement, taken at its exposure time, still shows the part of each recent
correction the robot had not yet executed, modelled as a dead time followed by a first-order
response. So the estimate neither waits for the robot nor double-counts a correction in
flight, and at rest it averages the tracker noise down like a growing window.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import InputError

# Relative error of the modelled execution of a correction (dead time + first-order lag
# against the real rate limits and servo): 20 %.
MODEL_ERROR = 0.2


class CorrectionAwareKalman:
    """Per-axis Kalman filter of the remaining error.

    Args:
        sigma_meas: Standard deviation of one frame's error measurement, per axis.
        sigma_walk: Random walk of the true error, per axis per √s (robot drift) .
        delay: Dead time from commanding a correction to the arm starting to move [s].
        tau: Time constant of the arm's response to a correction [s].
    """

    def __init__(
        self, sigma_meas: ArrayLike, sigma_walk: ArrayLike, delay: float, tau: float
    ) -> None:
        self.R = np.broadcast_to(np.asarray(sigma_meas, dtype=np.float64) ** 2, (6,)).copy()
        self.Q = np.broadcast_to(np.asarray(sigma_walk, dtype=np.float64) ** 2, (6,)).copy()
        if not (np.isfinite(self.R).all() and (self.R > 0).all() and np.isfinite(self.Q).all()):
            raise InputError("Kalman noise levels must be finite, measurement noise > 0")
        if not (math.isfinite(delay) and delay >= 0 and math.isfinite(tau) and tau > 0):
            raise InputError(f"delay {delay} and tau {tau} invalid; allowed delay >= 0, tau > 0")
        self.delay = delay
        self.tau = tau
        self.x: NDArray[np.float64] | None = None  # estimate of the remaining error
        self.P = np.full(6, np.inf)
        self._t = 0.0
        self._commands: deque[tuple[float, NDArray[np.float64]]] = deque()

    def _unexecuted(self, t: float) -> NDArray[np.float64]:
        """Part of the commanded corrections not yet seen by a measurement exposed at ``t``."""
        out = np.zeros(6)
        for t_cmd, u in self._commands:
            lag = t - t_cmd - self.delay
            out += u if lag <= 0 else u * math.exp(-lag / self.tau)
        return out

    def command(self, t: float, u: NDArray[np.float64]) -> None:
        """A correction ``u`` was sent at ``t``: the remaining error drops by it.

        How the arm executes it is only modelled, so the estimate grows less certain in
        proportion (``MODEL_ERROR`` of the correction): measurements then take over again.
        """
        if self.x is not None:
            self.x = self.x - u
            self.P = self.P + (MODEL_ERROR * np.asarray(u)) ** 2
        self._commands.append((t, np.asarray(u, dtype=np.float64).copy()))

    def measure(self, t_exposure: float, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fuse the error measured in a frame exposed at ``t_exposure``; returns the estimate."""
        pending = self._unexecuted(t_exposure)
        if self.x is None:
            self.x = z - pending
            self.P = self.R.copy()
        else:
            self.P = self.P + self.Q * max(t_exposure - self._t, 0.0)
            gain = self.P / (self.P + self.R)
            self.x = self.x + gain * (z - pending - self.x)
            self.P = (1.0 - gain) * self.P
        self._t = t_exposure
        # Forget corrections that have fully taken effect (below 1e-6 of their size).
        horizon = self.delay + self.tau * 14.0
        while self._commands and t_exposure - self._commands[0][0] > horizon:
            self._commands.popleft()
        return self.x

    def settled(self, t: float) -> bool:
        """Every correction has taken effect to 1 % by time ``t``."""
        return all(t - t_cmd > self.delay + 4.6 * self.tau for t_cmd, _ in self._commands)

    @property
    def sigma(self) -> NDArray[np.float64]:
        """Standard deviation of the estimate, per axis."""
        return np.sqrt(self.P)

    def reset(self) -> None:
        self.x = None
        self.P = np.full(6, np.inf)
