"""The project's correction cycle: measure at rest until the error is known, correct it all.

The paper corrects a fixed fraction of the error once per block of 10 frames, and stops at
the first block inside the tolerance. This cycle instead, with the robot at rest:

1. averages the error frame by frame and keeps its standard error, from the scatter of the
   frames and a floor from the tracker's known noise; the workpiece, at rest during the
   cycle, is estimated over every frame (`engine.filters.static_model`), so only the tool's
   noise is left in each frame;
2. stops as soon as every axis is inside its tolerance with margin: |mean| + k·σ ≤ tol, σ
   the standard error of the mean and of the taught relation together (a sequential test: a
   few frames when the robot is already there);
3. otherwise sends the whole of it in one correction (one DPM offset, executed at the
   schedule's full rate, or one PR move) as soon as that is expected to reach a confirmed
   convergence sooner than more frames would: a correction costs its execution and settling,
   but leaves an error that needs fewer frames to confirm. What was measured before a small
   correction still counts, moved by it (`RestEstimate`).
4. With DPM the frames keep counting while the correction executes: the schedule's ramps and
   the servo's lag are modelled, so each frame is the error the correction will leave plus
   the modelled motion still to come (`MovingEstimate`: the start's timing, the tool's lever
   and the path's chord fitted as bounded unknowns). The cycle decides again as soon as the
   model knows every axis's remaining motion, a few servo time constants before the arm is at
   rest, with the frames of the move's tail already counted. After a large PR move the
   frames of its servo tail say where it ended (`ServoTail`), so the next move is decided as
   it is done; after a small one the cycle waits for the FINE stop and the settling, and
   weighs another stop against staying over where the stops may land
   (`another_stop_sooner`).

So the time goes into moving and into the few frames the statistics need, not into fixed
blocks; and "converged" means the true error is inside the tolerance with high probability.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.dpc.error import TaughtPose, cycle_error
from engine.dpc.moving_estimate import MoveModel, MovingEstimate, ServoTail, known_after
from engine.dpc.rest_estimate import (
    CONFIDENCE,
    EXECUTION,
    ROTATION_LEVER,
    RestEstimate,
    another_stop_sooner,
    frames_to_confirm,
)
from engine.dpc.settings import DpcSettings
from engine.dpc.strategy import Cycle, Estimate, Execution, Observation
from engine.dpc.target_set import noise_ratio
from engine.errors import InputError
from engine.filters.static_model import StaticModelFilter
from engine.robot.motion import Trapezoid
from engine.tracker.frame import TrackerFrame
from engine.tracker.visibility import TargetState

MIN_FRAMES = 2  # at rest, before any decision
MIN_TEACH_FRAMES = 10  # a taught pose's standard error needs a scatter to come from
# The arm is at rest, for measuring, once its servo lag is below this fraction of the position
# tolerance (2.5 µm of 0.050 mm): what is left biases the mean of the next frames by less than
# a quarter of the finest standard error a cycle reaches (0.01 mm).
SETTLED = 0.05
# How far a frame during a DPM correction may be from the modelled path, as a share of the
# correction: its execution (1 %, `EXECUTION`) and W, P, R composed by DPM rather than added
# (0.1° over 8°, about 1 %).
PATH_SHARE = 0.02
# And beyond what the decision's estimate was unsure of, in its standard errors: a gate on one
# frame at a time, not the verdict (whose bound is the sequential `CONFIDENCE`).
PATH_SIGMAS = 3.0

Aim = tuple[NDArray[np.float64], NDArray[np.float64]]


@dataclass(frozen=True)
class StepwiseFacts:
    """What the stepwise cycle needs to know of the cell (SI units).

    Attributes:
        u_max: Largest single correction per axis (the DPM per-path limits).
        sigma_frame: The tracker's noise of one frame's error, per axis (a floor for the
            scatter, so two equal frames never look certain).
        servo_tau: The arm's servo time constant [s].
        lever: Displacement of the TCP per squared radian of a rotation's servo lag [m/rad²]
            (bounded by the arm's reach: the lag is along the commanded path, so a rotation
            about the TCP moves it only to second order).
        ramp_lag: The servo lag behind a correction executed at the DPM's full rate, per axis
            (rate × servo time constant) [m, rad].
        itp: The controller's interpolation period [s]: a DPM offset within one period's
            limit is applied at the next period or the one after.
        stop_sigma: Per-axis position scatter of a FINE stop [m] (the arm's repeatability,
            ISO RP over 3.62 for a 3-D Gaussian): a PR move's end is known only to this.
        move_limits: The controller's linear acceleration [m/s²], rotation speed [rad/s] and
            rotation acceleration [rad/s²]: how long a PR move takes (None: its distance at
            the PR speed).
        fine_settle: The controller's settling after a FINE move reaches its position [s]:
            the first guess of a move's time beyond its motion, until one is measured.
        rate: The tracker's frame rate [Hz].
        call_time: What one call to the controller takes [s].
        dpm_start: How long after a DPM offset is sent the controller begins applying it [s]
            (`CellFacts.dpm_start`).
        dpm_taps: The smoothing a link gives DPM's ramp (`smoothing_taps`); None: none.
    """

    u_max: NDArray[np.float64]
    sigma_frame: NDArray[np.float64]
    servo_tau: float
    lever: float
    ramp_lag: NDArray[np.float64]
    itp: float
    stop_sigma: float
    move_limits: tuple[float, float, float] | None
    fine_settle: float
    rate: float
    call_time: float
    dpm_start: float
    dpm_taps: NDArray[np.float64] | None = None


class StepwiseCycle(Cycle):
    """The stepwise cycle in ``settings.mode`` (``dpm`` or ``pr``), as a strategy of the
    runner.

    Args:
        settings: Tolerances, the cap of frames (``filter_length``), the PR speed and the
            settling after a PR move (``pr_settle``).
        taught, R_C_U: The desired relation and the user frame's orientation in C.
        facts: What the cycle needs to know of the cell.

    Raises:
        InputError: The pose was taught over too few frames for its standard error.
    """

    def __init__(
        self,
        settings: DpcSettings,
        taught: TaughtPose,
        R_C_U: NDArray[np.float64],
        facts: StepwiseFacts,
    ) -> None:
        if taught.frames < MIN_TEACH_FRAMES or not np.all(np.isfinite(taught.sigma(False))):
            raise InputError(
                "the stepwise cycle needs the taught relation's standard error: teach the "
                f"pose over at least {MIN_TEACH_FRAMES} frames (it was taught over "
                f"{taught.frames})"
            )
        self.settings, self.taught, self.R_C_U, self.facts = settings, taught, R_C_U, facts
        self.tol = settings.tolerance
        self.dpm = settings.mode == "dpm"
        self.lever_w = taught.lever()
        self.sigma_frame = facts.sigma_frame
        self.frame_period = 1 / facts.rate
        self.dpm_rate = facts.ramp_lag / facts.servo_tau  # DPM's rate limit per axis
        tol = self.tol
        self.still = SETTLED * np.repeat([float(tol[:3].min()), float(tol[3:].min())], 3)
        self.stop_var = np.repeat([facts.stop_sigma**2, 0.0], 3)
        # What a FINE move takes beside its motion (the calls, the in-position wait, the
        # controller's settling, the poll that sees it done): the cell's figure until one
        # move has measured it.
        self.fine_overhead = facts.fine_settle + self.frame_period
        self.latency = 0.0  # the tracker's, from exposure to delivery [s]
        centroid = np.zeros(3) if taught.workpiece_centroid is None else taught.workpiece_centroid
        self.workpiece = StaticModelFilter(centroid, reference=taught.workpiece)
        self.epoch = self.workpiece.epoch
        self.estimate = RestEstimate(self.sigma_frame)
        self.total = np.zeros(6)  # the DPM offsets of this path so far (DPM cuts beyond)
        self.t_ready = -np.inf  # frames exposed before this see the arm still moving
        # A DPM correction's execution, modelled: the frames taken while it executes, and at
        # rest after it, estimate the error it leaves (PR moves: frames at rest only).
        self.moving: MovingEstimate | None = None
        self.tail: ServoTail | None = None  # a large PR move's servo decay, fitted
        self.decide_now = False  # decide on the fit's value at the move's end
        # Without DPM: the error of the commanded pose, as distinct from the arm's. A FINE
        # stop's error is the arm's and the next move replaces it, so a correction aims at
        # the commanded pose, estimated over every landing so far (each one the commanded
        # error plus its stop's scatter) and moved exactly by each correction.
        self.aim: Aim = (np.zeros(6), np.full(6, np.inf))
        self.aim_mean, self.aim_var = self.aim
        self.aim_after: Callable[[int], NDArray[np.float64]] | None = None
        self.var = np.full(6, np.inf)  # the decision's estimate: its variance and frames
        self.sem = np.full(6, np.inf)
        self.sigma_taught = np.full(6, np.inf)
        self.n = 0
        # A correction's path: the error and variance it was decided on, the correction,
        # and the commanded pose's error it aimed at.
        self.path: tuple[NDArray[np.float64], ...] | None = None
        self.move: MoveModel | None = None  # a PR move's execution, modelled
        # The tool's targets seen: the most seen so far (their points in C and the TCP, the
        # floor's reference) and the set of the frames now counted.
        self.full: tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]] | None = None
        self.seen: tuple[int, ...] = ()
        self.basis = (
            f"|error| + {CONFIDENCE:g}σ inside the tolerance on every axis (σ: the estimate's "
            f"standard error and the taught pose's; {CONFIDENCE:g}: tested at every frame, with "
            f"the risk of one 3σ test)"
        )

    # -- the cycle's start ----------------------------------------------------------------

    def begin(self, backlog: list[TrackerFrame]) -> None:
        """The workpiece as averaged while teaching, for as long as the frames agree with it;
        the frames queued since (the approach, the handshake) are read for it."""
        for frame in backlog:
            if (W0 := frame.pose("workpiece")) is not None:
                self.workpiece.update(W0)
        self.epoch = self.workpiece.epoch
        if backlog:
            self.latency = backlog[-1].t_delivery - backlog[-1].t_exposure

    def restart(self) -> None:
        """A confirmed jump: what was measured no longer counts (the workpiece's own filter
        restarts by itself on a jump of the workpiece)."""
        self._forget()

    def _forget(self) -> None:
        self.estimate = RestEstimate(self.sigma_frame)
        if self.moving is not None:
            self.moving.clear(forget_prior=True, floor=self.sigma_frame)
        self.tail = None
        self.aim = (np.zeros(6), np.full(6, np.inf))

    # -- frames ---------------------------------------------------------------------------

    def step(self, obs: Observation, execution: Execution | None) -> Estimate | None:
        frame = obs.frame
        if not self.latency:
            self.latency = frame.t_delivery - frame.t_exposure
        W = None if obs.T_C_W is None else self.workpiece.update(obs.T_C_W)  # at rest
        e = (
            None
            if obs.T_C_T is None or W is None
            else cycle_error(obs.T_C_T, W, self.taught, self.R_C_U)
        )
        if obs.T_C_T is not None:
            self._targets(frame, obs.T_C_T)
        if self.workpiece.epoch != self.epoch:
            # The workpiece moved, or left the taught average: what was measured against the
            # old estimate of it no longer counts.
            self.epoch = self.workpiece.epoch
            self._forget()
        if execution is not None and not self._executing(frame, e, execution):
            return None
        if e is None:
            return None  # no decision on a frame without both models
        measured = self._measured(frame, e)
        if measured is None:
            return None
        mean, self.var, self.n = measured
        return self._estimate(frame, mean)

    def _targets(self, frame: TrackerFrame, T_C_T: NDArray[np.float64]) -> None:
        """A change of the tool's targets seen: a pose from fewer is noisier (the floor grows
        by `noise_ratio`) and biased otherwise: what was measured with the others no longer
        counts."""
        tool = frame.models["tool"]
        seen = np.flatnonzero(tool.states == TargetState.VISIBLE)
        if self.full is None or len(seen) > len(self.full[0]):
            self.full = (seen, tool.points_C.copy(), T_C_T[:3, 3].copy())
        key = tuple(int(i) for i in seen)
        if key == self.seen:
            return
        first, self.seen = not self.seen, key
        full, points, tcp = self.full
        ratio = 1.0
        if set(key) <= {int(i) for i in full}:
            ratio = noise_ratio(points, full, seen, tcp)
        self.sigma_frame = self.facts.sigma_frame * ratio
        if not first:
            self._forget()

    def _executing(
        self, frame: TrackerFrame, e: NDArray[np.float64] | None, execution: Execution
    ) -> bool:
        """A correction in flight: take the frame into its models; once it is done (True),
        wait out the settling unless the model of the motion takes the frames."""
        done = execution.done
        if self.moving is not None and not (
            execution.timed and self.moving.as_modelled(frame.t_delivery, done)
        ):
            # Not executed as modelled (a joint at its speed limit, a call that stalled):
            # what was known before it still holds; wait the motion out.
            self.estimate = RestEstimate(self.sigma_frame)
            self.estimate.prior, self.estimate.prior_var = self.moving.prior
            self.moving, self.path = None, None
        if not done:
            if e is not None:
                if self.moving is not None:
                    self.moving.add(frame.t_exposure, e)
                if self.tail is not None:
                    self.tail.add(frame.t_exposure, e)
            return False
        # Done at the latest when the runner saw it (after a stall, long after this frame).
        end = execution.t_done
        assert end is not None
        self.t_ready = end + self.settle_time(execution.u)
        if not self.dpm:  # what the move took beside its motion: calls, FINE, polling
            took = end - execution.t_sent - self.move_time(execution.u)
            self.fine_overhead = max(took, 0.0)
        if self.tail is not None:
            # Where the move ended but for the FINE stop's scatter, which the frames at rest
            # will measure: what they start from, and enough to decide on now when another
            # move is sure anyway.
            fitted = self.tail.value() if execution.timed else None
            self.tail = None
            if fitted is not None:
                # The tail's frames see the arm with the last stop's error still in it (a
                # joint's offset, kept until the next FINE stop draws a new one): the
                # commanded pose's error is the fit less that error, one stop's scatter, and
                # where the arm now stands has a new one in its place, another.
                ended, fit_var = fitted
                self.aim = (ended, fit_var + self.stop_var)
                self.estimate = RestEstimate(self.sigma_frame)
                self.estimate.prior = ended
                self.estimate.prior_var = fit_var + 2 * self.stop_var
                self.decide_now = True
        return True

    def _measured(
        self, frame: TrackerFrame, e: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], int] | None:
        """The error's estimate on this frame (mean, variance, frames), or None while there
        is none: the tail's fit at a move's end, the moving model's, or the frames at rest."""
        if self.decide_now:
            self.decide_now = False
            mean, sem = self.estimate.value()
            return mean, sem**2, 0
        if self.moving is not None:
            self.moving.add(frame.t_exposure, e)
            if self.moving.n_known < MIN_FRAMES:
                return None  # part of the arm's remaining motion still unmodelled
            mean, var = self.moving.value()
            return mean, var, self.moving.n_known
        if frame.t_exposure < self.t_ready:
            return None  # no decision on a moving arm
        self.estimate.add(e)
        if self.estimate.conflicts():
            # What was carried is not what the frames measure: neither it nor the aim built
            # on the same chain counts any more.
            self.estimate.forget_prior()
            self.aim = (np.zeros(6), np.full(6, np.inf))
        if self.estimate.frames < MIN_FRAMES:
            return None
        mean, sem = self.estimate.value()
        return mean, sem**2, self.estimate.frames

    def _estimate(self, frame: TrackerFrame, mean: NDArray[np.float64]) -> Estimate:
        """The estimate the runner judges: the error, and where the tool truly is against
        where it was taught: the measured error's standard error (every sample shares the
        workpiece's averaged rotation, whose error through the lever to the TCP does not
        average out) and the taught relation's own, which no frame of the cycle can see."""
        w_sem = self.workpiece.rotation_sem()
        self.sem = np.sqrt(self.var + np.repeat([self.lever_w * w_sem, w_sem], 3) ** 2)
        self.aim_mean, self.aim_var, self.aim_after = mean, self.var, None
        if not self.dpm:
            self.aim_mean, self.aim_var, self.aim_after = self.commanded(mean, self.var)
        self.sigma_taught = self.taught.sigma(self.workpiece.holds_reference)
        self.mean = mean
        return Estimate(mean, np.hypot(self.sem, self.sigma_taught), frame.t_exposure, self.basis)

    def expected(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """While a correction executes, where its frames should be.

        With DPM: the error it leaves plus the modelled motion still to come (what the
        decision knew, less the correction, plus `MovingEstimate.remaining`), within the
        start's timing (a period either way, at the schedule's rate). Without: the error less
        the share of the move executed (`MoveModel`: the profile through the servo), the old
        stop's error going with it, within the start's window and four stops' scatter. Both
        within what the decision's estimate was unsure of (`PATH_SIGMAS`) and 2 % of the correction
        (its execution, W, P, R composed rather than added, a rotation's lever)."""
        path = self.path
        if path is None or (self.dpm and self.moving is None):
            return None
        mean, var, u, aim = path
        size = np.repeat([np.linalg.norm(u[:3]), np.linalg.norm(u[3:])], 3)
        width = PATH_SIGMAS * np.sqrt(var) + PATH_SHARE * size
        width[:3] += ROTATION_LEVER * size[3]  # a rotation moves the TCP through the tool frame
        if self.moving is not None:
            width += 2 * self.dpm_rate * self.facts.itp
            return mean - u + self.moving.remaining(t), width
        if self.move is None:
            return None
        share, slack = self.move.done(t)
        step = u + mean - aim  # this stop's own error goes with the move
        width += np.abs(step) * slack
        width[:3] += 4 * self.facts.stop_sigma
        return mean - step * share, width

    # -- the decision ---------------------------------------------------------------------

    def decide(self, estimate: Estimate, inside: bool) -> NDArray[np.float64] | None:
        if inside or not self.should_correct(self.mean, self.sem, self.sigma_taught, self.n):
            return None
        u_max = self.facts.u_max
        u = np.clip(self.mean if self.dpm else self.aim_mean, -u_max, u_max)
        if self.dpm:  # within what DPM still allows on this path
            u = np.clip(u, -u_max - self.total, u_max - self.total)
        return u

    def sent(self, execution: Execution) -> None:
        """What is known now, moved by the correction and made uncertain by its execution, is
        what the frames after it start from."""
        u, facts = execution.u, self.facts
        applied = self.total.copy()  # the offsets on this path before this one
        if self.dpm:
            self.total = self.total + u
        prior = (self.mean, self.var) if self.dpm else (self.aim_mean, self.aim_var)
        self.estimate = RestEstimate(self.sigma_frame)
        self.estimate.prior, self.estimate.prior_var = prior
        self.estimate.corrected(u, 0.0 if self.dpm else facts.stop_sigma)
        if not self.dpm:  # the commanded pose moved by the correction, to its execution
            self.aim = (self.estimate.prior, self.estimate.prior_var - self.stop_var)
        self.moving, self.move = None, None
        self.path = (self.mean, self.var, u, self.aim_mean)
        if not self.dpm and facts.move_limits is not None:
            # The move starts once the PR is written and L PR[i] reaches the controller (two
            # calls and a half after the first, read_pose), at its next period or a bit later.
            t0 = execution.t_sent + 2.5 * facts.call_time
            window = 2 * facts.itp + facts.call_time
            self.move = MoveModel(
                u, t0, window, self.settings.pr_speed, facts.move_limits, facts.servo_tau, facts.itp
            )
        if self.dpm:
            t_begin = execution.t_sent + facts.dpm_start  # applied from then on
            moved = (self.estimate.prior, self.estimate.prior_var)
            self.moving = self.begin_model(u, t_begin, moved, applied)
        elif EXECUTION * np.linalg.norm(u[:3]) >= facts.stop_sigma:
            # A move large enough that its execution error, not the FINE stop's scatter, is
            # what it leaves: its servo tail tells where it ends. The profile ends its
            # planned duration after the calls that start it and the next period (two
            # periods, late rather than early).
            t_end = execution.t_sent + self.move_time(u) + 2 * facts.itp
            self.tail = ServoTail(t_end, facts.servo_tau, self.sigma_frame)

    def begin_model(
        self,
        u: NDArray[np.float64],
        t_begin: float,
        prior: Aim | None = None,
        applied: NDArray[np.float64] | None = None,
    ) -> MovingEstimate:
        """The model of a DPM correction ``u`` the schedule begins applying at ``t_begin``,
        after ``applied`` on the same path."""
        f = self.facts
        return MovingEstimate(
            u, t_begin, f.itp, self.dpm_rate, f.servo_tau, f.lever, self.sigma_frame, self.still,
            prior, applied, f.dpm_taps, f.itp,
        )  # fmt: skip

    # -- the cost model -------------------------------------------------------------------

    def settle_time(self, u: NDArray[np.float64]) -> float:
        """How long after the correction has been executed the arm is still moving [s].

        Every joint lags its command through the same first-order servo, so the tool lags
        along its commanded path: by the translation's rate × τ in position and the
        rotation's rate × τ in orientation (at most the correction itself), each decaying
        with τ. A rotation about the TCP displaces the TCP only to second order, lever × lag²
        (measured 2.6 µm for 0.2° on the M-20iA). Wait until all are below SETTLED of the
        tolerance. Without DPM, FINE has waited for the servo; the arm's structure settles
        for ``pr_settle``."""
        if not self.dpm:
            return self.settings.pr_settle
        tol, f = self.tol, self.facts
        lagging = np.minimum(np.abs(u), f.ramp_lag)
        lag_pos, lag_rot = float(lagging[:3].max()), float(lagging[3:].max())
        rest_pos, rest_rot = SETTLED * float(tol[:3].min()), SETTLED * float(tol[3:].min())
        decays = (lag_pos / rest_pos, lag_rot / rest_rot, f.lever * lag_rot**2 / rest_pos)
        return f.servo_tau * float(np.log(max(*decays, 1.0)))

    def move_time(self, u: NDArray[np.float64]) -> float:
        """How long the controller's linear move of ``u`` takes [s]: the slower of its
        translation's and its rotation's trapezoidal profiles (the speed asked for)."""
        limits, speed = self.facts.move_limits, self.settings.pr_speed
        if limits is None:
            return float(np.linalg.norm(u[:3])) / speed
        accel, rot_speed, rot_accel = limits
        lin = Trapezoid.plan(float(np.linalg.norm(u[:3])), speed, accel)
        rot = Trapezoid.plan(float(np.linalg.norm(u[3:])), rot_speed, rot_accel)
        return max(lin.duration, rot.duration)

    def frames_busy(self, u: NDArray[np.float64]) -> float:
        """Frames a correction ``u`` costs before the frames that see its end arrive: with
        DPM until they know the motion to its end (see `known_after`); without, the move,
        what a FINE move takes beside it (as last measured, the poll that sees it done
        included) and the settling; then the tracker's latency."""
        f = self.facts
        if self.dpm:
            span = 0.0 if f.dpm_taps is None else (len(f.dpm_taps) - 1) * f.itp
            busy = known_after(u, self.dpm_rate, f.servo_tau, f.itp, self.still, span)
        else:
            busy = self.move_time(u) + self.fine_overhead + self.settle_time(u)
        return (busy + self.latency) / self.frame_period

    def cost_of_correcting(
        self, mean: NDArray[np.float64], sem: NDArray[np.float64], fixed: NDArray[np.float64]
    ) -> float:
        """Frames until a confirmed convergence if the cycle corrects ``mean`` now: those the
        correction takes to execute and settle, then those its residual error needs to be
        confirmed: the estimate's own error and a FINE stop's scatter (one sigma), known to
        the estimate's precision with the execution's added (a large correction's residual is
        measured afresh; one more small correction, if it needs it, is not counted)."""
        stop_sigma = self.facts.stop_sigma
        u = np.clip(mean, -self.facts.u_max, self.facts.u_max)
        after = RestEstimate(self.sigma_frame)
        after.prior, after.prior_var = mean, sem**2
        after.corrected(u, 0.0 if self.dpm else stop_sigma)
        left = sem.copy()  # the error expected after it
        left[:3] = np.hypot(left[:3], 0.0 if self.dpm else stop_sigma)
        # Then the frames that confirm, never fewer than a decision needs.
        confirm = frames_to_confirm(left, after.prior_var, self.sigma_frame, fixed, self.tol)
        return self.frames_busy(u) + max(confirm, MIN_FRAMES)

    def commanded(
        self, mean: NDArray[np.float64], var: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], Callable[[int], NDArray[np.float64]]]:
        """Without DPM, the commanded pose's error: what was known of it (the aim) and this
        landing's frames, less their stop's scatter; its mean, its variance, and its
        variance once k more frames of this landing are in (``mean``, ``var``: the landing's
        own estimate, where nothing is known of the commanded pose)."""
        m_f, v_f = self.estimate.frames_only()
        aim, stop_var, sigma_frame = self.aim, self.stop_var, self.sigma_frame
        w_a = np.where(np.isfinite(aim[1]), 1 / aim[1], 0.0)
        w_f = np.where(np.isfinite(v_f), 1 / (v_f + stop_var), 0.0)
        if np.all(w_a + w_f > 0):
            var = 1 / (w_a + w_f)
            mean = (np.where(w_a > 0, aim[0], 0.0) * w_a + m_f * w_f) * var

        def after(k: int) -> NDArray[np.float64]:
            info = np.where(np.isfinite(v_f), 1 / v_f, 0.0) + k / sigma_frame**2
            return np.asarray(1 / (w_a + 1 / (1 / info + stop_var)))

        return mean, var, after

    def should_correct(
        self,
        mean: NDArray[np.float64],
        sem: NDArray[np.float64],
        fixed: NDArray[np.float64],
        n: int,
    ) -> bool:
        """Correct now: it is expected to confirm convergence sooner than more frames (without
        DPM, averaged over where the FINE stops may land: `another_stop_sooner`); or neither
        can confirm (the workpiece not yet known well enough) and the error is surely there;
        or the cap of frames is reached (correct what is left)."""
        if n >= self.settings.filter_length:
            return True
        wait = frames_to_confirm(mean, sem**2, self.sigma_frame, fixed, self.tol)
        cost = self.cost_of_correcting(mean, sem, fixed)
        if not self.dpm and np.isfinite(cost):
            choice = self._another_stop(mean, sem, fixed)
            if choice is not None:
                return choice
        if cost < wait:
            return True
        return bool(np.isinf(cost) and np.any(np.abs(mean) > CONFIDENCE * sem))

    def _another_stop(
        self, mean: NDArray[np.float64], sem: NDArray[np.float64], fixed: NDArray[np.float64]
    ) -> bool | None:
        """A FINE stop lands anywhere in the arm's scatter: weigh where this one and the next
        may truly be, not one sigma of each. The next is aimed at the commanded pose's error
        (this stop's own error goes with it)."""
        u = np.clip(self.aim_mean, -self.facts.u_max, self.facts.u_max)
        stop_cost = self.frames_busy(u)
        after = RestEstimate(self.sigma_frame)
        after.prior, after.prior_var = self.aim_mean, self.aim_var
        after.corrected(u, self.facts.stop_sigma)
        beside = after.prior_var - self.aim_var  # the move's execution and its stop's scatter
        aim_after = self.aim_after
        assert aim_after is not None  # set with the aim, without DPM

        def landing_after(k: int) -> NDArray[np.float64]:
            """The next landing's variance if k more frames first refine the aim."""
            return aim_after(k) + beside

        return another_stop_sooner(
            mean, sem**2, after.prior_var, stop_cost, self.sigma_frame, fixed, self.tol,
            landing_after,
        )  # fmt: skip
