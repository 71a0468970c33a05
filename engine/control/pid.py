"""The paper's PID (equation 15), discrete, per axis, on the six pose-error components.

``u = Kp·e + Ki·∫e dt + Kd·de/dt`` with e = [x, y, z (m), w, p, r (rad)] in the user frame and
u the correction sent to the robot (DPM offsets, or the change of a position register). The
robot integrates corrections, so ``Kp`` is per correction (dimensionless, 0 < Kp < 2 for a
stable loop), ``Ki`` in 1/s and ``Kd`` in s.

- Anti-windup: the integrator stops integrating an axis while its output is saturated in the
  direction of the error (conditional integration), and its contribution is bounded by the
  output limit.
- The derivative acts on the filtered error, through a first-order low-pass of time constant
  ``derivative_tau``.
- The output is clamped per axis to ``u_max`` (the DPM limits of one correction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import InputError

KP_MAX = 1.9  # [-] beyond 2 a loop that corrects once per measurement oscillates and diverges
KI_MAX = 50.0  # [1/s] an integrator closing the whole error in 20 ms: beyond any use here
KD_MAX = 5.0  # [s] a derivative looking 5 s ahead: beyond any use here
DERIVATIVE_TAU = 0.05  # [s] the derivative's low-pass: 1.5 tracker frames, smooths one frame


def _axes(values: ArrayLike, what: str, lo: float, hi: float) -> NDArray[np.float64]:
    try:
        arr = np.broadcast_to(np.asarray(values, dtype=np.float64), (6,)).copy()
    except (TypeError, ValueError):
        raise InputError(
            f"{what} must be one number or six (X, Y, Z, W, P, R), got {values!r}"
        ) from None
    if not np.isfinite(arr).all():
        raise InputError(f"{what} must be finite, got {arr.tolist()}")
    if np.any(arr < lo) or np.any(arr > hi):
        raise InputError(f"{what} = {arr.tolist()} out of range; allowed {lo} to {hi} per axis")
    return arr


@dataclass(frozen=True)
class PidGains:
    """Per-axis gains (X, Y, Z, W, P, R); a scalar applies to all six.

    Raises:
        InputError: A gain is negative, NaN, or Kp is so large that the loop diverges.
    """

    kp: ArrayLike
    ki: ArrayLike = field(default_factory=lambda: np.zeros(6))  # [1/s]
    kd: ArrayLike = field(default_factory=lambda: np.zeros(6))  # [s]

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _axes(self.kp, "Kp", 0.0, KP_MAX))
        object.__setattr__(self, "ki", _axes(self.ki, "Ki [1/s]", 0.0, KI_MAX))
        object.__setattr__(self, "kd", _axes(self.kd, "Kd [s]", 0.0, KD_MAX))

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(Kp, Ki, Kd), each (6,)."""
        return np.asarray(self.kp), np.asarray(self.ki), np.asarray(self.kd)


def closed_loop_radius(
    gains: PidGains, dt: float, derivative_tau: float = DERIVATIVE_TAU
) -> NDArray[np.float64]:
    """Per axis, the spectral radius of the correction loop that `Pid` closes when each
    correction is executed before the next estimate, ``dt`` seconds later: the error
    e' = e − u, with u from the same discrete law (integral including this estimate, derivative
    through its low-pass). Below 1 the loop converges; at 1 or more it oscillates or diverges.
    """
    kp, ki, kd = gains.arrays()
    alpha = dt / (derivative_tau + dt)
    out = np.empty(6)
    for i in range(6):
        # State (e, I, d) after an estimate; one correction and the next estimate map it to:
        # e' = (1 - Kp) e - Ki I - Kd d;  I' = I + e' dt;  d' = (1 - a) d + a (e' - e) / dt.
        row_e = np.array([1 - kp[i], -ki[i], -kd[i]])
        A = np.vstack(
            [
                row_e,
                np.array([0.0, 1.0, 0.0]) + dt * row_e,
                np.array([0.0, 0.0, 1 - alpha]) + alpha / dt * (row_e - [1.0, 0.0, 0.0]),
            ]
        )
        if ki[i] == 0:  # the integral then feeds nothing back: leave its own (unit) mode out
            A = A[np.ix_([0, 2], [0, 2])]
        out[i] = float(np.abs(np.linalg.eigvals(A)).max())
    return out


class Pid:
    """Discrete PID on six axes with anti-windup and a filtered derivative.

    Args:
        gains: Kp, Ki, Kd per axis.
        u_max: Largest correction per axis per call [m, m, m, rad, rad, rad].
        derivative_tau: Time constant of the derivative's low-pass [s].
    """

    def __init__(
        self, gains: PidGains, u_max: ArrayLike, derivative_tau: float = DERIVATIVE_TAU
    ) -> None:
        self.gains = gains
        self.u_max = _axes(u_max, "u_max", 0.0, math.inf)
        if not math.isfinite(derivative_tau) or derivative_tau < 0:
            raise InputError(f"derivative_tau {derivative_tau} invalid; allowed >= 0 s")
        self.derivative_tau = derivative_tau
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(6)  # ∫e dt
        self._e_prev: NDArray[np.float64] | None = None
        self._d = np.zeros(6)  # filtered de/dt

    def update(self, error: ArrayLike, dt: float) -> NDArray[np.float64]:
        """The correction for an error measured ``dt`` seconds after the previous one."""
        e = np.asarray(error, dtype=np.float64)
        if e.shape != (6,) or not np.isfinite(e).all():
            raise InputError(f"PID error must be 6 finite numbers, got {error!r}")
        if not math.isfinite(dt) or dt <= 0:
            raise InputError(f"PID dt {dt} invalid; allowed > 0 s")
        kp, ki, kd = self.gains.arrays()
        if self._e_prev is not None and kd.any():
            alpha = dt / (self.derivative_tau + dt)
            self._d += alpha * ((e - self._e_prev) / dt - self._d)
        self._e_prev = e
        # Conditional integration: not on an axis already saturated in the error's direction.
        u_pi = kp * e + ki * self.integral + kd * self._d
        saturated = (np.abs(u_pi) >= self.u_max) & (np.sign(u_pi) == np.sign(e))
        self.integral = np.where(saturated, self.integral, self.integral + e * dt)
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(ki > 0, self.u_max / ki, np.inf)
        self.integral = np.clip(self.integral, -bound, bound)
        u = kp * e + ki * self.integral + kd * self._d
        return np.clip(u, -self.u_max, self.u_max)
