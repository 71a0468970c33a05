"""The stepwise cycle's estimate of the error at rest, and how many frames confirm it.

`RestEstimate` averages the frames taken since the arm came to rest, with a standard error from
their scatter (never below the tracker's known one-frame noise), and carries what was known
before a correction over it: moved by the correction, made uncertain by how well a correction
is executed, combined with the new frames by inverse variance. `frames_to_confirm` says how
many more frames an estimate needs before every axis is inside its tolerance with a k-sigma
margin.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

# k: converged when |mean| + k·sem <= tolerance on every axis. The verdict is tested at every
# frame after a correction, up to the cycle's cap of frames: a sequential test, and one
# repeated at every look accepts a pose just outside its tolerance more often than a single
# test does. At 3σ, 0.66–0.78 % of the time over the LR Mate's 29 looks (a cap of 30 frames)
# and 0.99–1.17 % over the M-20iA's 89 (a cap of 90), not the 0.135 % of one 3σ test. 3.5 is
# the constant bound whose risk over 29 looks is that of one 3σ test, 0.13–0.15 % (Pocock's
# design: one boundary for a fixed number of looks); over 89 it is 0.19–0.23 %, 1.4–1.7 times
# that (3.6 would match it there). Simulated with Gaussian frames, with and without a carried
# estimate: tests/test_rest_estimate.py.
CONFIDENCE = 3.5
# How well a correction is executed, as a bound: to 1 % of its size on every axis (the
# controller's user frame is taught to 0.05–0.1°, 0.1–0.2 %, and the arm's kinematic errors
# add a few 0.1 % over a small move), and a rotation moves the TCP by up to 1 mm per radian
# (the controller's tool frame is taught to 0.2–0.3 mm). A 0.1 mm correction is thus known to
# 1 µm, and what was measured before it still counts; a 20 mm one is not, and starts afresh.
EXECUTION = 0.01
ROTATION_LEVER = 1e-3  # [m/rad]
# What was carried over a correction this many standard errors from the frames since (their
# difference's, on some axis) is not what they measure: a fit a bad frame leant on, a model
# that did not hold. It is dropped and the frames stand alone. A true one is that far once in
# 16 000 per axis.
PRIOR_CONFLICT = 4.0


def frames_to_confirm(
    error: NDArray[np.float64],
    var: NDArray[np.float64],
    sigma_frame: NDArray[np.float64],
    sigma_fixed: NDArray[np.float64],
    tol: NDArray[np.float64],
) -> float:
    """How many more frames an estimate ``error`` of variance ``var`` needs before every axis
    is confirmed inside: |error| + k·sqrt(var' + sigma_fixed²) <= tol, each frame adding
    1/sigma_frame² to the inverse variance (inf where no number of frames can do)."""
    return float(frames_to_confirm_each(error[None, :], var, sigma_frame, sigma_fixed, tol)[0])


def frames_to_confirm_each(
    errors: NDArray[np.float64],
    var: NDArray[np.float64],
    sigma_frame: NDArray[np.float64],
    sigma_fixed: NDArray[np.float64],
    tol: NDArray[np.float64],
) -> NDArray[np.float64]:
    """`frames_to_confirm` for each row of ``errors`` (k × 6) at once."""
    margin = (tol - np.abs(errors)) / CONFIDENCE
    room = margin**2 - sigma_fixed**2
    ok = np.all((margin > 0) & (room > 0), axis=1)
    safe = np.where(room > 0, room, 1.0)
    need = np.max(np.maximum(sigma_frame**2 * (1 / safe - 1 / var), 0.0), axis=1)
    return np.where(ok, need, np.inf)


# Where a FINE stop may land, per axis, in units of its scatter: a fixed quadrature of the
# normal distribution (seeded: every run decides the same way on the same frames).
LANDINGS = np.random.default_rng(0).standard_normal((256, 6))
# Before a new stop, whether waiting this many more frames first would aim it better (a
# doubling ladder: the estimate's error halves every fourfold).
LOOK_AHEAD = (2, 4, 8)


def _bail_out_fixed_point(frames: NDArray[np.float64], bail: float) -> float:
    """V with V = mean(min(frames, bail + V)), exactly: with the k smallest below the cap
    bail + V, V = (their sum + (N − k)·bail) / k; the k whose cap falls between its k-th and
    (k+1)-th smallest is the one (inf when no landing is ever confirmed)."""
    f = np.sort(frames)
    n = len(f)
    k = np.arange(1, n + 1)
    finite = np.isfinite(f)
    below = np.cumsum(np.where(finite, f, 0.0))
    v = (below + (n - k) * bail) / k
    cap = bail + v
    upper = np.append(f[1:], np.inf)
    fits = finite & (f < cap) & (cap <= upper)
    return float(v[np.argmax(fits)]) if fits.any() else float("inf")


def another_stop_sooner(
    mean: NDArray[np.float64],
    var: NDArray[np.float64],
    landing_var: NDArray[np.float64],
    stop_cost: float,
    sigma_frame: NDArray[np.float64],
    sigma_fixed: NDArray[np.float64],
    tol: NDArray[np.float64],
    landing_after: Callable[[int], NDArray[np.float64]] | None = None,
) -> bool | None:
    """Without DPM, whether correcting now (a new FINE stop) is expected to confirm
    convergence in fewer frames than staying with where the arm stands; None when a new
    stop's landings would not confirm as they are (a large correction, whose execution error
    needs a further one: not a choice between stops).

    Every stop lands somewhere in the arm's scatter, so both sides are averages over where
    the error truly is: here, over the estimate's posterior N(``mean``, ``var``); after a new
    stop, over N(0, ``landing_var``) (the estimate's error and the stop's scatter). Either way
    a landing that turns out bad is corrected again once its frames have told it (the frames
    that know it to half its scatter), at ``stop_cost`` frames and the expected frames of a
    fresh landing, V, the fixed point of V = E[min(frames to confirm a landing, judge + cost +
    V)]. A new stop is put off while a few more frames first would aim it better:
    ``landing_after(k)`` is the landing's variance with k more frames (by default ``var``
    is the part of ``landing_var`` they shrink)."""
    v, judge = _fresh_landing(landing_var, stop_cost, sigma_frame, sigma_fixed, tol)
    if not np.isfinite(v):
        return None  # no landing of such a stop confirms as is: not a choice between stops
    here = frames_to_confirm_each(
        mean + np.sqrt(var) * LANDINGS, var, sigma_frame, sigma_fixed, tol
    )
    stay = float(np.mean(np.minimum(here, judge + stop_cost + v)))
    if stop_cost + v >= stay:
        return False
    # A new stop, but perhaps after a few more frames: they aim it better (the estimate's own
    # error is part of where it lands), at the price of waiting for them.
    for k in LOOK_AHEAD:
        if landing_after is None:  # the estimate's own error is the part frames shrink
            later = landing_var - var + 1 / (1 / var + k / sigma_frame**2)
        else:
            later = landing_after(k)
        v_k, _ = _fresh_landing(later, stop_cost, sigma_frame, sigma_fixed, tol)
        if k + v_k < v:
            return False
    return True


def _fresh_landing(
    landing_var: NDArray[np.float64],
    stop_cost: float,
    sigma_frame: NDArray[np.float64],
    sigma_fixed: NDArray[np.float64],
    tol: NDArray[np.float64],
) -> tuple[float, float]:
    """The expected frames to confirm from a new stop landing with ``landing_var``, a bad
    landing corrected again (V), and the frames that tell a landing (that know it to half
    its scatter)."""
    judge = float(np.max(3 * sigma_frame[:3] ** 2 / landing_var[:3]))
    land = np.sqrt(landing_var)
    fresh = np.maximum(
        frames_to_confirm_each(land * LANDINGS, landing_var, sigma_frame, sigma_fixed, tol), 2.0
    )
    return _bail_out_fixed_point(fresh, judge + stop_cost), judge


class RestEstimate:
    """Per-axis estimate of the error while the robot is at rest, carried over corrections.

    The frames since the robot came to rest give a mean and its standard error (the sample
    scatter, never below ``floor``, the tracker's known noise of one frame); what was known
    before the last correction, moved by the correction and made uncertain by its execution,
    is combined with them by inverse variance.
    """

    def __init__(self, floor: NDArray[np.float64]) -> None:
        self.floor = floor
        self.prior = np.zeros(6)
        self.prior_var = np.full(6, np.inf)
        self._start()

    def _start(self) -> None:
        self._n = 0
        self._first = np.zeros(6)  # sums of the samples' deviations from the first sample,
        self._sum = np.zeros(6)  # which keeps the variance's arithmetic exact for any offset
        self._sum_sq = np.zeros(6)

    def add(self, e: NDArray[np.float64]) -> None:
        if self._n == 0:
            self._first = np.array(e, dtype=np.float64)
        d = e - self._first
        self._n += 1
        self._sum += d
        self._sum_sq += d * d

    @property
    def frames(self) -> int:
        return self._n

    def value(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The error and its standard error per axis (the prior alone before any frame)."""
        if self._n == 0:
            return self.prior.copy(), np.sqrt(self.prior_var)
        m_f, v_f = self.frames_only()
        w = 1 / v_f
        w_p = np.where(np.isfinite(self.prior_var), 1 / self.prior_var, 0.0)
        mean = (m_f * w + self.prior * w_p) / (w + w_p)
        return mean, 1 / np.sqrt(w + w_p)

    def frames_only(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The frames' own mean and its variance per axis, without the prior (inf with none)."""
        n = self._n
        if n == 0:
            return np.zeros(6), np.full(6, np.inf)
        d_mean = self._sum / n
        sd = self.floor
        if n > 2:
            sd = np.sqrt(np.maximum(self._sum_sq - n * d_mean**2, 0.0) / (n - 1))
        return self._first + d_mean, np.maximum(sd, self.floor) ** 2 / n

    def conflicts(self) -> bool:
        """The frames since the last correction disagree with what was carried over it
        (`PRIOR_CONFLICT`); from two frames on."""
        if self._n < 2 or not np.any(np.isfinite(self.prior_var)):
            return False
        m_f, v_f = self.frames_only()
        gap = np.abs(m_f - self.prior)
        with np.errstate(invalid="ignore"):
            return bool(np.any(gap > PRIOR_CONFLICT * np.sqrt(v_f + self.prior_var)))

    def forget_prior(self) -> None:
        """The frames stand alone."""
        self.prior, self.prior_var = np.zeros(6), np.full(6, np.inf)

    def corrected(self, u: NDArray[np.float64], stop_sigma: float = 0.0) -> None:
        """A correction ``u`` was executed: what was known moves by it, made uncertain by its
        execution and by ``stop_sigma``, the position scatter of a FINE stop [m] (a move
        ends somewhere new within the arm's repeatability); new frames follow."""
        mean, sem = self.value()
        # A misaligned frame or the arm's errors put part of a correction onto the other
        # axes: its size, not its own component, bounds every axis.
        execution = np.repeat(
            [EXECUTION * np.linalg.norm(u[:3]), EXECUTION * np.linalg.norm(u[3:])], 3
        )
        execution[:3] += ROTATION_LEVER * float(np.linalg.norm(u[3:]))
        execution[:3] = np.hypot(execution[:3], stop_sigma)
        self.prior, self.prior_var = mean - u, sem**2 + execution**2
        self._start()
