"""The error a DPM correction will leave, estimated from the frames taken while it executes.

A correction of several degrees runs for a second at the DPM schedule's rate limit; the
position channels finish long before the rotation does. What the controller executes is known
from what was sent: each channel ramps at its per-period limit from when the offset arrived,
and the arm follows through its first-order servo. So every frame taken meanwhile is the final
error plus the motion still to come, and the motion to come is modelled, except for

- when it began: the write's transit and the interpolation period's phase put the start
  within ``timing`` of the model's; one unknown shift delta for all channels, entering each
  frame through the channel's velocity (linear in delta; a frame counts on an axis only while
  the model's curvature over ``timing`` is small);
- how the remaining rotation moves the true TCP: the controller turns about its own tool
  frame, taught to a few 0.1 mm, and its model of the arm is not the arm's, so the position
  moves by M·rho for a remaining rotation rho, M unknown but bounded (`ROTATION_LEVER` per
  radian); and a rotation's servo lag displaces the TCP to second order (the path's chord),
  b·s(t) with s the lag's square relative to its largest, b bounded by ``lever`` × lag²;
- how well the controller executes the motion still to come (`EXECUTION` of it): a frame
  counts on an axis only once that is small.

So the frames fit a linear model, the final error e (6), delta, M (3 × 3) and b (3), with the
bounds as Gaussian priors and what was known before the correction, moved by it, as e's
prior: Bayesian least squares, per axis weighted by the tracker's noise (or the residuals'
scatter when larger). After the motion the same model goes on taking the frames at rest,
where it is simply their average, so the estimate carries over from moving to rest.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.dpc.rest_estimate import EXECUTION, ROTATION_LEVER
from engine.geometry import matrix_to_wpr, wpr_to_matrix
from engine.robot.motion import Trapezoid

# Beyond this many frames on an axis its residuals' scatter is trusted over the known noise,
# if larger (as `RestEstimate` trusts a sample's scatter from three frames on).
SCATTER_FRAMES = 2
# The controller reports the offset consumed within the model's timing and once more that
# (the poll's own transit) of the ramp's modelled end.
PERIOD_SLACK = 1.0
N_PARAMS = 19  # e (6), delta, M (9), b (3)
_E, _M, _B = np.arange(6), np.arange(7, 16), np.arange(16, 19)  # their indices
_STEP = 1e-5  # [s] step of the numerical derivative in time


def smoothing_taps(boxes: tuple[int, ...]) -> NDArray[np.float64] | None:
    """The weights, one a period from the first, of a profile sent through moving averages of
    ``boxes`` periods each (a link that shapes DPM's offsets, Stream Motion's); None for
    none (the controller's own DPM, the ramp as it is)."""
    if not boxes:
        return None
    taps = np.ones(1)
    for n in boxes:
        taps = np.convolve(taps, np.ones(n) / n)
    return taps


def _lagged(
    s: NDArray[np.float64],
    u: NDArray[np.float64],
    rate: NDArray[np.float64],
    tau: float,
    taps: NDArray[np.float64] | None = None,
    itp: float = 0.0,
) -> NDArray[np.float64]:
    """What the arm has executed, per channel, ``s`` seconds after a ramp to ``u`` at ``rate``
    began: the ramp (then hold), smoothed by ``taps`` (weights one period ``itp`` apart, each
    a copy of the ramp that much later: servo and averages are linear and time-invariant, so
    the order does not matter), through a first-order servo of time constant ``tau``."""
    if taps is None:
        return _ramp_lagged(s, u, rate, tau)
    return np.asarray(sum(w * _ramp_lagged(s - k * itp, u, rate, tau) for k, w in enumerate(taps)))


def _ramp_lagged(
    s: NDArray[np.float64], u: NDArray[np.float64], rate: NDArray[np.float64], tau: float
) -> NDArray[np.float64]:
    """`_lagged` of the plain ramp."""
    size = np.abs(u)
    T = size / rate  # each channel's ramp duration
    ramp = np.clip(s, 0.0, T)
    # During the ramp the servo output is rate·(s − τ(1 − e^{−s/τ})); after it the lag left at
    # the ramp's end decays with τ.
    done = rate * (ramp - tau * (1 - np.exp(-ramp / tau)))
    lag_end = size - done
    y = np.where(s > T, size - lag_end * np.exp(-np.maximum(s - T, 0.0) / tau), done)
    return np.asarray(np.sign(u) * np.where(s > 0, y, 0.0))


def known_after(
    u: NDArray[np.float64],
    rate: NDArray[np.float64],
    tau: float,
    timing: float,
    still: NDArray[np.float64],
    span: float = 0.0,
) -> float:
    """How long after its modelled start a DPM correction ``u`` is known on every axis [s]:
    each channel's ramp and the timing (the ramp's end out of the shift's range), then the
    decay of its lag until what the model leaves out is below ``still``: for a decaying lag L
    the linear model in the shift misses L·(e^{T/τ} − 1 − T/τ) over a timing T; the execution
    misses `EXECUTION` of the whole group's lag (position, orientation), as in
    `MovingEstimate.add`; a smoothed profile ends ``span`` later. No estimate needs building
    for it (the cycle's cost model asks it every frame)."""
    size = np.abs(u)
    T = size / rate
    lag = rate * tau * (1 - np.exp(-T / tau))
    k = timing / tau
    group = np.repeat([np.linalg.norm(lag[:3]), np.linalg.norm(lag[3:])], 3)
    missed = lag * (np.expm1(k) - k) + EXECUTION * group
    with np.errstate(divide="ignore"):
        decay = tau * np.log(np.maximum(missed / still, 1.0))
    return float(np.max(np.where(size > 0, T + span + timing + decay, 0.0)))


class MovingEstimate:
    """The error left by one DPM correction ``u``, from the frames taken while it executes
    and after.

    Args:
        u: The offset sent [m, rad].
        t_begin: The model's time the schedule began applying it [s, the frames' clock].
        timing: How far either way of ``t_begin`` it may truly have begun [s] (one sigma of
            the shift's prior).
        rate: DPM's per-channel rate limit [m/s, rad/s].
        servo_tau: The arm's servo time constant [s].
        lever: A rotation lag's second-order displacement of the TCP [m/rad²].
        floor: One frame's noise of the error, per axis.
        still: Per axis, how little of the remaining motion may be unmodelled for a frame to
            count [m, rad].
        prior: What was known of the error before, moved by the correction: mean and
            variance per axis (inf where nothing).
        applied: The DPM offset already applied on this path before ``u`` [m, rad] (DPM turns
            the tool by the sums of W, P, R over the path).
        taps: The profile's smoothing, weights one interpolation period ``itp`` apart
            (`smoothing_taps`); None: the ramp as DPM applies it.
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
        prior: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
        applied: NDArray[np.float64] | None = None,
        taps: NDArray[np.float64] | None = None,
        itp: float = 0.0,
    ) -> None:
        self.u = np.array(u, dtype=np.float64)
        self.taps, self.itp = taps, itp
        self.span = 0.0 if taps is None else (len(taps) - 1) * itp  # the smoothing's length
        self.t_begin, self.timing = t_begin, timing
        self.rate, self.tau = rate, servo_tau
        self.floor, self.still = floor, still
        self.lag_rot = float(np.linalg.norm(np.minimum(np.abs(self.u[3:]), rate[3:] * servo_tau)))
        self.chord = lever * self.lag_rot**2  # the bound on b
        # The longest channel's ramp, and the smoothing's tail after it.
        self.duration = float((np.abs(self.u) / rate).max()) + self.span
        # DPM turns the tool by the W, P, R sums of the whole path's offsets as one rotation:
        # those applied before this one, and this one's as it executes.
        self.applied = np.zeros(6) if applied is None else np.array(applied, dtype=np.float64)
        self._R_end_T = wpr_to_matrix(*(self.applied[3:] + self.u[3:])).T
        self.prior = prior if prior is not None else (np.zeros(6), np.full(6, np.inf))
        self.clear()

    def clear(self, forget_prior: bool = False, floor: NDArray[np.float64] | None = None) -> None:
        """Forget the frames (and the prior): they were measured against a workpiece
        estimate now gone, or with other targets; ``floor``: the noise of the frames to come,
        if it changed (a pose from fewer targets is noisier)."""
        if forget_prior:
            self.prior = (np.zeros(6), np.full(6, np.inf))
        if floor is not None:
            self.floor = floor
        # Per axis: the normal equations of that axis's equations over the 19 parameters.
        self._A = np.zeros((6, N_PARAMS, N_PARAMS))
        self._c = np.zeros((6, N_PARAMS))
        self._yy = np.zeros(6)
        self._n = np.zeros(6, dtype=int)
        self._H = np.zeros((N_PARAMS, N_PARAMS))  # sum of the axes' A, each over its floor²
        self._G = np.zeros(N_PARAMS)
        self._P0, self._g0 = self._prior_terms()
        self.n_known = 0  # frames that counted on every axis

    def as_modelled(self, t: float, done: bool) -> bool:
        """Whether the controller reporting the offset ``done`` (or not) at ``t`` agrees with
        the model: the ramp ends within ``timing`` and a period of the model's end (a joint
        at its speed limit, for one, makes the controller take longer)."""
        end = self.t_begin + self.duration
        slack = self.timing + PERIOD_SLACK * self.timing
        return (t >= end - slack) if done else (t <= end + slack)

    def known_after(self) -> float:
        """How long after the modelled start every axis counts [s] (`known_after`)."""
        return known_after(self.u, self.rate, self.tau, self.timing, self.still, self.span)

    def remaining(self, t: float, shift: float = 0.0) -> NDArray[np.float64]:
        """The motion still to come at ``t`` [m, rad], with the start moved by ``shift``."""
        s = np.full(6, t - self.t_begin - shift)
        return self.u - _lagged(s, self.u, self.rate, self.tau, self.taps, self.itp)

    def add(self, t: float, e: NDArray[np.float64]) -> bool:
        """A frame exposed at ``t`` with the measured error ``e``; True when every axis of it
        counted."""
        # The motion to come as modelled, and with the start shifted by ±h (its derivative
        # in the shift) and by ±timing (how far the linear model in the shift is right).
        shifts = np.array([0.0, _STEP, -_STEP, self.timing, -self.timing])
        since = t - self.t_begin - shifts[:, None]
        rest = self.u - _lagged(since, self.u, self.rate, self.tau, self.taps, self.itp)
        mid = rest[0]
        v = (rest[1] - rest[2]) / (2 * _STEP)  # d remaining / d delta
        curve = np.maximum(
            np.abs(rest[3] - mid - self.timing * v), np.abs(rest[4] - mid + self.timing * v)
        )
        # The execution's error is bounded by the size of what is still to come, not by its
        # own component (a misaligned frame puts part of it onto the other axes).
        execution = np.repeat(
            [EXECUTION * np.linalg.norm(mid[:3]), EXECUTION * np.linalg.norm(mid[3:])], 3
        )
        counts = curve + execution <= self.still
        if not counts.any():
            return False
        rho = mid[3:]
        s = 0.0
        if self.lag_rot > 0:
            s = float(np.linalg.norm(np.minimum(np.abs(rho), self.rate[3:] * self.tau)))
            s = (s / self.lag_rot) ** 2
        y = e - mid
        # DPM turns the tool by the channels' sums as one rotation Rz(R)·Ry(P)·Rx(W), so the
        # orientation error left at the end is the measured one composed with the rotation
        # to come, exactly (a difference of W, P, R would be off by their products); the
        # shift enters through the same composition.
        R_e = wpr_to_matrix(*e[3:])
        y[3:] = self._orientation_left(R_e, mid)
        ahead, behind = self._orientation_left(R_e, rest[1]), self._orientation_left(R_e, rest[2])
        v[3:] = -(ahead - behind) / (2 * _STEP)
        # Each axis's equation: its own final error, the shift, and for a position axis its
        # row of M and its chord coefficient.
        X = np.zeros((6, N_PARAMS))
        X[_E, _E] = 1.0
        X[:, 6] = v
        for i in range(3):
            X[i, 7 + 3 * i : 10 + 3 * i] = rho
            X[i, 16 + i] = s
        idx = np.flatnonzero(counts)
        outer = X[idx, :, None] * X[idx, None, :]
        self._A[idx] += outer
        self._c[idx] += X[idx] * y[idx, None]
        w = 1 / self.floor[idx] ** 2
        self._H += np.tensordot(w, outer, axes=1)
        self._G += w @ (X[idx] * y[idx, None])
        self._yy[idx] += y[idx] ** 2
        self._n[idx] += 1
        known = bool(counts.all())
        self.n_known += known
        return known

    def _orientation_left(
        self, R_e: NDArray[np.float64], rest: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The orientation error at the end, from the measured error rotation ``R_e`` with
        ``rest`` still to come."""
        done = wpr_to_matrix(*(self.applied[3:] + self.u[3:] - rest[3:]))
        return np.array(matrix_to_wpr(R_e @ done @ self._R_end_T))

    def _prior_terms(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The priors' precision and information vector (fixed until the prior changes)."""
        mean0, var0 = self.prior
        precision = np.zeros((N_PARAMS, N_PARAMS))
        g = np.zeros(N_PARAMS)
        known = np.isfinite(var0)
        p_e = np.where(known, 1 / np.where(known, var0, 1.0), 0.0)
        precision[_E, _E] = p_e
        g[:6] = p_e * np.where(known, mean0, 0.0)
        precision[6, 6] = self.timing**-2
        precision[_M, _M] = ROTATION_LEVER**-2
        precision[_B, _B] = max(self.chord, 1e-12) ** -2
        # Axes never seen nor known before stay unknown: keep the system solvable.
        precision[_E[~known], _E[~known]] = 1e-30
        return precision, g

    def _solve(
        self, inflate: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The fit's parameters and covariance, each axis's noise the known floor (times
        ``inflate``, per axis, where its residuals scatter more)."""
        precision = self._P0 + self._H
        g = self._g0 + self._G
        if inflate is not None:
            for i in np.flatnonzero(inflate > 1.0):  # take back part of that axis's weight
                w = (1 - 1 / inflate[i]) / self.floor[i] ** 2
                precision -= w * self._A[i]
                g -= w * self._c[i]
        # numpy's inverse, not scipy's LAPACK: the latter's own BLAS threads spin beside
        # another process's (the benchmark's two workers took 2.3 times as long).
        cov = np.asarray(np.linalg.inv(precision), dtype=np.float64)
        theta: NDArray[np.float64] = cov @ g
        return theta, cov

    def value(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The final error per axis and its variance (inf where nothing is known)."""
        var = self.floor**2
        theta, cov = self._solve()
        # Where an axis's residuals scatter more than the tracker's known noise, trust them.
        rss = self._yy - 2 * self._c @ theta + np.einsum("j,ijk,k->i", theta, self._A, theta)
        # Degrees of freedom left on each axis: its frames less what the fit spent on them
        # (the trace of that axis's share of the hat matrix).
        spent = np.einsum("ijk,kj->i", self._A, cov) / var
        dof = np.maximum(self._n - spent, 1.0)
        excess = np.where(self._n > SCATTER_FRAMES, np.maximum(rss, 0.0) / dof / var, 1.0)
        if np.any(excess > 1.0):
            theta, cov = self._solve(excess)
        # What a counted frame's model may leave out (below ``still``) may lean the same way
        # on every frame: it does not average out.
        out_var = np.array(np.diag(cov)[:6], dtype=np.float64) + self.still**2
        unknown = (self._n == 0) & ~np.isfinite(self.prior[1])
        out_var[unknown] = np.inf
        return theta[:6], out_var


# The servo tail's frames count once this share of the lag at the profile's end is left (1.2
# servo time constants): the path's chord, second order in the lag, is then under a tenth of
# its size at the end (a few µm at most: 2.6 µm for the M-20iA's 0.2°, measured).
TAIL_SHARE = 0.3
TAIL_FRAMES = 3  # a line through fewer is no fit
# A tail frame this many of its noise's standard deviations off the fitted decay is not the
# arm's (a bad frame that got through the gate during the move, which leans a fit of three to
# five frames far off): no fit, and the frames at rest tell where the move ended. For Gaussian
# frames a residual beyond it comes once in 10⁹.
TAIL_OUTLIER = 6.0


class ServoTail:
    """Where a linear move (L PR[i] FINE) ends, from the frames of its servo tail.

    When the controller's profile has ended, every joint's command stands still and its lag
    decays with the servo's time constant: to first order in the lag the TCP's remaining
    motion does too, the same exponential on every axis, whatever the path and the joints'
    share of it. So per axis the error is a + c·exp(−(t − t_end)/τ), a linear fit in (a, c)
    with no model of the path, the profile's shape or the start's timing (a later end only
    scales c). What the fit cannot know is the FINE stop's landing, drawn when the move is
    done: a is where the move ended before it.

    Args:
        t_end: When the profile ends [s, the frames' clock]; frames before it are not used.
        servo_tau: The arm's servo time constant [s].
        floor: One frame's noise of the error, per axis.
    """

    def __init__(self, t_end: float, servo_tau: float, floor: NDArray[np.float64]) -> None:
        self.t_end, self.tau, self.floor = t_end, servo_tau, floor
        self._x: list[float] = []
        self._y: list[NDArray[np.float64]] = []

    def add(self, t: float, e: NDArray[np.float64]) -> None:
        """A frame exposed at ``t`` with the measured error ``e``."""
        x = float(np.exp(-(t - self.t_end) / self.tau))
        if t > self.t_end and x <= TAIL_SHARE:
            self._x.append(x)
            self._y.append(np.array(e, dtype=np.float64))

    @property
    def frames(self) -> int:
        return len(self._x)

    def value(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The error where the move ends (before its FINE stop) and its variance per axis,
        or None with too few frames or a frame the decay does not explain (`TAIL_OUTLIER`)."""
        if len(self._x) < TAIL_FRAMES:
            return None
        X = np.column_stack([np.ones(len(self._x)), self._x])
        XtX_inv = np.linalg.inv(X.T @ X)
        Y = np.array(self._y)
        coef = XtX_inv @ X.T @ Y
        # Each residual's own standard deviation: the floor less what the fit took of it.
        leverage = np.einsum("ij,jk,ik->i", X, XtX_inv, X)
        spread = np.sqrt(np.maximum(1.0 - leverage, 1e-12))[:, None] * self.floor
        if np.any(np.abs(Y - X @ coef) > TAIL_OUTLIER * spread):
            return None
        a: NDArray[np.float64] = coef[0]
        return a, XtX_inv[0, 0] * self.floor**2


class MoveModel:
    """Where a linear move (``L PR[i] FINE``) of ``u`` puts the error as it executes: the
    controller's common trapezoidal profile (translation and rotation on one path parameter,
    the slower leading, as `engine.robot.motion.LinearPath` plans it) through the arm's
    first-order servo, sampled once an interpolation period; its start known within a window.

    Args:
        u: The correction (x, y, z [m], w, p, r [rad]).
        t_start: The earliest the profile can start [s], and ``window`` how much later [s].
        speed: The move's linear speed [m/s]; ``limits``: the controller's linear
            acceleration [m/s²], rotation speed [rad/s] and rotation acceleration [rad/s²].
        servo_tau, itp: The servo's time constant and the interpolation period [s].
    """

    def __init__(
        self,
        u: NDArray[np.float64],
        t_start: float,
        window: float,
        speed: float,
        limits: tuple[float, float, float],
        servo_tau: float,
        itp: float,
    ) -> None:
        accel, rot_speed, rot_accel = limits
        lin = Trapezoid.plan(float(np.linalg.norm(u[:3])), speed, accel)
        rot = Trapezoid.plan(float(np.linalg.norm(u[3:])), rot_speed, rot_accel)
        lead = lin if lin.duration >= rot.duration else rot
        self.u, self.t_start, self.window = np.asarray(u, dtype=np.float64), t_start, window
        steps = int(np.ceil((lead.duration + 12 * servo_tau) / itp)) + 1
        self.t = np.arange(steps) * itp
        s = np.array([lead.fraction(t) if lead.length > 0 else 1.0 for t in self.t])
        alpha = 1.0 - np.exp(-itp / servo_tau) if servo_tau > 0 else 1.0
        y = np.empty_like(s)
        acc = 0.0
        for k, target in enumerate(s):  # the servo follows its command once a period
            acc += alpha * (target - acc)
            y[k] = acc
        self.y = y
        self.speed = float(np.max(np.abs(np.diff(y)), initial=0.0)) / itp  # [1/s] at most

    def done(self, t: float) -> tuple[float, float]:
        """The share of ``u`` executed at ``t`` [s], and how far it may be off from it (the
        start's window at the fastest the share changes)."""
        mid = t - self.t_start - self.window / 2
        share = float(np.interp(mid, self.t, self.y, left=0.0, right=1.0))
        return share, min(self.speed * self.window / 2, 1.0)
