"""The error a DPM correction will leave, estimated from the frames taken while it executes.

A correction of several degrees runs for a second at the DPM schedule's rate limit; the
position channels finish long before the rotation does. What the controller executes is known
from what was sent: each channel ramps at its per-period limit from when the offset arrived,
and the arm follows through its first-order servo. So every frame taken meanwhile is the final
error plus the motion still to come, and the motion to come is modelled, except for

- when it began (the write's transit and the interpolation period's phase: within ``timing``
  of the model's start), which matters only while a channel still moves fast;
- how the remaining rotation moves the true TCP: the controller turns about its own tool
  frame, taught to a few 0.1 mm, and its model of the arm is not the arm's, so the position
  moves by M·rho for a remaining rotation rho, M unknown but bounded (`ROTATION_LEVER` per
  radian); and a rotation's servo lag displaces the TCP to second order (the path's chord),
  b·s(t) with s the lag's square relative to its largest, b bounded by ``lever`` × lag².

Per position axis this is a linear model, the final error p and the unknown coefficients
[p, M_row, b], with the bounds as Gaussian priors (p has none): Bayesian least squares over the
frames whose remaining translation is known to a small fraction of the tolerance. Orientation
frames count once what is unknown of the remaining rotation (its timing, its execution) is as
small; each is then a sample of the final orientation error.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.dpc.rest_estimate import EXECUTION, ROTATION_LEVER

# Beyond this many frames their own scatter is trusted over the known noise, if larger.
SCATTER_FRAMES = 8
# The controller reports the offset consumed within the model's timing and this many of it
# again (the poll's own transit) of the ramp's modelled end.
PERIOD_SLACK = 1.0


def _lagged(s: NDArray[np.float64], u: NDArray[np.float64], rate: NDArray[np.float64], tau: float):
    """What the arm has executed, per channel, ``s`` seconds after a ramp to ``u`` at ``rate``
    began: the ramp (then hold) through a first-order servo of time constant ``tau``."""
    size = np.abs(u)
    T = size / rate  # each channel's ramp duration
    ramp = np.minimum(s, T)
    # During the ramp the servo output is rate·(s − τ(1 − e^{−s/τ})); after it the lag left at
    # the ramp's end decays with τ.
    done = rate * (ramp - tau * (1 - np.exp(-ramp / tau)))
    after = np.maximum(s - T, 0.0)
    lag_end = size - done
    y = np.where(s > T, size - lag_end * np.exp(-after / tau), done)
    return np.sign(u) * np.where(s > 0, y, 0.0)


class MovingEstimate:
    """The error left by one DPM correction ``u``, from frames taken while it executes.

    Args:
        u: The offset sent [m, rad].
        t_begin: The model's time the schedule began applying it [s, the frames' clock].
        timing: How far either way of ``t_begin`` it may truly have begun [s].
        rate: DPM's per-channel rate limit [m/s, rad/s].
        servo_tau: The arm's servo time constant [s].
        lever: A rotation lag's second-order displacement of the TCP [m/rad²].
        floor: One frame's noise of the error, per axis (the measured scatter's floor).
        still: Per axis, how little of the remaining motion may be unknown for a frame to
            count [m, rad].
    """

    def __init__(
        self,
        u: NDArray[np.float64],
        t_begin: float,
        timing: float,
        rate: NDArray[np.float64],
        servo_tau: float,
        lever: float,
        floor: NDArray[np.float64],
        still: NDArray[np.float64],
    ) -> None:
        self.u = np.array(u, dtype=np.float64)
        self.t_begin, self.timing = t_begin, timing
        self.rate, self.tau = rate, servo_tau
        self.floor, self.still = floor, still
        self.lag_rot = float(np.linalg.norm(np.minimum(np.abs(self.u[3:]), rate[3:] * servo_tau)))
        self.chord = lever * self.lag_rot**2  # the bound on b
        self.duration = float((np.abs(self.u) / rate).max())  # the longest channel's ramp
        self.clear()

    def clear(self) -> None:
        """Forget the frames (they were measured against a workpiece estimate now gone)."""
        # Per position axis: the regression's normal equations over [p, M_row (3), b].
        self._xtx = np.zeros((5, 5))
        self._xty = np.zeros((3, 5))
        self._yty = np.zeros(3)
        self.n_pos = 0
        self._rot: list[NDArray[np.float64]] = []
        self.n_known = 0  # frames that counted on every axis

    def as_modelled(self, t: float, done: bool) -> bool:
        """Whether the controller reporting the offset ``done`` (or not) at ``t`` agrees with
        the model: the ramp ends within ``timing`` and a period of the model's end (a joint
        at its speed limit, for one, makes the controller take longer)."""
        end = self.t_begin + self.duration
        slack = self.timing + PERIOD_SLACK * self.timing
        return (t >= end - slack) if done else (t <= end + slack)

    def remaining(self, t: float, shift: float = 0.0) -> NDArray[np.float64]:
        """The motion still to come at ``t`` [m, rad], with the start moved by ``shift``."""
        s = np.full(6, t - self.t_begin - shift)
        return self.u - _lagged(s, self.u, self.rate, self.tau)

    def add(self, t: float, e: NDArray[np.float64]) -> bool:
        """A frame exposed at ``t`` with the measured error ``e``; True when every axis of it
        counted (what is unknown of the remaining motion is small on all)."""
        mid = self.remaining(t)
        early, late = self.remaining(t, -self.timing), self.remaining(t, self.timing)
        unknown = np.abs(late - early) / 2 + EXECUTION * np.abs(mid)
        rho = mid[3:]
        if np.all(unknown[:3] <= self.still[:3]):
            s = 0.0
            if self.lag_rot > 0:
                s = float(np.linalg.norm(np.minimum(np.abs(rho), self.rate[3:] * self.tau)))
                s = (s / self.lag_rot) ** 2
            x = np.concatenate([[1.0], rho, [s]])
            y = e[:3] - mid[:3]
            self._xtx += np.outer(x, x)
            self._xty += y[:, None] * x[None, :]
            self._yty += y * y
            self.n_pos += 1
        if rot := bool(np.all(unknown[3:] <= self.still[3:])):
            self._rot.append(e[3:] - rho)
        known = rot and bool(np.all(unknown[:3] <= self.still[:3]))
        self.n_known += known
        return known

    def known_after(self) -> float:
        """How long after the modelled start every axis's remaining motion is known to
        ``still`` [s]: each channel's ramp, then the decay of its lag (its timing's and its
        execution's share) below ``still``."""
        size = np.abs(self.u)
        T = size / self.rate
        lag = self.rate * self.tau * (1 - np.exp(-T / self.tau))
        share = np.sinh(self.timing / self.tau) + EXECUTION
        with np.errstate(divide="ignore"):
            decay = self.tau * np.log(np.maximum(lag * share / self.still, 1.0))
        return float(np.max(np.where(size > 0, T + decay, 0.0)))

    def value(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The final error per axis and its variance (inf where no frame has counted)."""
        mean, var = np.zeros(6), np.full(6, np.inf)
        n = self.n_pos
        if n >= 1:
            sigma = self.floor[:3]
            prior = np.diag([0.0, *[ROTATION_LEVER**-2] * 3, max(self.chord, 1e-12) ** -2])
            for i in range(3):
                precision = self._xtx / sigma[i] ** 2 + prior
                cov = np.linalg.inv(precision)
                theta = cov @ self._xty[i] / sigma[i] ** 2
                mean[i], var[i] = theta[0], cov[0, 0]
                if n > SCATTER_FRAMES:  # the residuals' scatter, if above the known noise
                    rss = self._yty[i] - 2 * theta @ self._xty[i] + theta @ self._xtx @ theta
                    excess = max(rss, 0.0) / (n - len(theta)) / sigma[i] ** 2
                    var[i] *= max(excess, 1.0)
        if self._rot:
            r = np.array(self._rot)
            sd = self.floor[3:]
            if len(r) > SCATTER_FRAMES:
                sd = np.maximum(r.std(axis=0, ddof=1), sd)
            mean[3:], var[3:] = r.mean(axis=0), sd**2 / len(r)
        return mean, var
