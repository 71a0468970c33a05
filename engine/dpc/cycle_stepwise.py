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

import contextlib
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.dpc.cycle_pr import PR_INDEX
from engine.dpc.error import TaughtPose, cycle_error
from engine.dpc.loop import (
    CycleLog,
    Observer,
    StopRequest,
    dpm_tracking,
    ended_by_alarm_or_stop,
    refuse_unreachable,
    timed_frames,
)
from engine.dpc.moving_estimate import MovingEstimate, ServoTail, known_after
from engine.dpc.rest_estimate import (
    CONFIDENCE,
    EXECUTION,
    RestEstimate,
    another_stop_sooner,
    frames_to_confirm,
)
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import InputError
from engine.filters.static_model import StaticModelFilter
from engine.geometry import apply_pose_error
from engine.interfaces import RobotLink, TrackerStream
from engine.robot.motion import Trapezoid

MIN_FRAMES = 2  # at rest, before any decision
MIN_TEACH_FRAMES = 10  # a taught pose's standard error needs a scatter to come from
# The arm is at rest, for measuring, once its servo lag is below this fraction of the position
# tolerance (2.5 µm of 0.050 mm): what is left biases the mean of the next frames by less than
# a quarter of the finest standard error a cycle reaches (0.01 mm).
SETTLED = 0.05


def run_stepwise_cycle(
    link: RobotLink,
    stream: TrackerStream,
    taught: TaughtPose,
    R_C_U: NDArray[np.float64],
    settings: DpcSettings,
    io: IoMap,
    u_max: NDArray[np.float64],
    sigma_frame: NDArray[np.float64],
    settle: float,
    servo_tau: float,
    lever: float,
    ramp_lag: NDArray[np.float64],
    *,
    itp: float,
    stop_sigma: float = 0.0,
    move_limits: tuple[float, float, float] | None = None,
    fine_settle: float = 0.0,
    observer: Observer | None = None,
    stop: StopRequest | None = None,
) -> CycleResult:
    """Run the stepwise cycle in ``settings.mode`` (``dpm`` or ``pr``).

    Args:
        u_max: Largest single correction per axis (the DPM per-path limits).
        sigma_frame: The tracker's noise of one frame's error, per axis (a floor for the
            scatter, so two equal frames never look certain).
        settle: Wait after a correction is executed before measuring again [s].
        servo_tau: The arm's servo time constant [s]: after a DPM correction the cycle waits
            until the lag has decayed (``settle`` is the wait after a PR move's FINE).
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
        Others: as `engine.dpc.cycle_dpm.run_dpm_cycle`.
    """
    if taught.frames < MIN_TEACH_FRAMES or not np.all(np.isfinite(taught.sigma(False))):
        raise InputError(
            "the stepwise cycle needs the taught relation's standard error: teach the pose "
            f"over at least {MIN_TEACH_FRAMES} frames (it was taught over {taught.frames})"
        )

    tol = settings.tolerance
    log = CycleLog(observer, stop)
    dpm = settings.mode == "dpm"
    lever_w = taught.lever()
    t_in_tol: float | None = None
    mean = np.full(6, np.nan)
    reason = "timeout"

    def send(u: NDArray[np.float64]) -> None:
        """Send one full correction (one DPM offset, or one PR move); it runs meanwhile."""
        if dpm:
            link.dpm_write(u)  # the last one was executed before the arm was measured again
        else:
            link.write_pr(PR_INDEX, apply_pose_error(link.read_pose(), u, np.eye(3)))
            link.move_pr(PR_INDEX, settings.pr_speed)
        log.correction(u)

    def settle_time(u: NDArray[np.float64]) -> float:
        """How long after the correction has been executed the arm is still moving [s]."""
        if not dpm:
            return settle  # FINE has waited for the servo; the arm's structure settles
        # Every joint lags its command through the same first-order servo, so the tool lags
        # along its commanded path: by the translation's rate × τ in position and the
        # rotation's rate × τ in orientation (at most the correction itself), each decaying
        # with τ. A rotation about the TCP displaces the TCP only to second order, lever × lag²
        # (measured 2.6 µm for 0.2° on the M-20iA). Wait until all are below SETTLED of the
        # tolerance.
        lagging = np.minimum(np.abs(u), ramp_lag)
        lag_pos, lag_rot = float(lagging[:3].max()), float(lagging[3:].max())
        rest_pos, rest_rot = SETTLED * float(tol[:3].min()), SETTLED * float(tol[3:].min())
        decays = (lag_pos / rest_pos, lag_rot / rest_rot, lever * lag_rot**2 / rest_pos)
        return servo_tau * float(np.log(max(*decays, 1.0)))

    def move_time(u: NDArray[np.float64]) -> float:
        """How long the controller's linear move of ``u`` takes [s]: the slower of its
        translation's and its rotation's trapezoidal profiles (the speed asked for)."""
        if move_limits is None:
            return float(np.linalg.norm(u[:3])) / settings.pr_speed
        accel, rot_speed, rot_accel = move_limits
        lin = Trapezoid.plan(float(np.linalg.norm(u[:3])), settings.pr_speed, accel)
        rot = Trapezoid.plan(float(np.linalg.norm(u[3:])), rot_speed, rot_accel)
        return max(lin.duration, rot.duration)

    def begin(
        u: NDArray[np.float64],
        t_begin: float = 0.0,
        prior: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
        applied: NDArray[np.float64] | None = None,
    ) -> MovingEstimate:
        """The model of a DPM correction ``u`` the schedule begins applying at ``t_begin``,
        after ``applied`` on the same path."""
        return MovingEstimate(
            u, t_begin, itp, rate, servo_tau, lever, sigma_frame, still, prior, applied
        )

    def cost_of_correcting(
        mean: NDArray[np.float64], sem: NDArray[np.float64], fixed: NDArray[np.float64]
    ) -> float:
        """Frames until a confirmed convergence if the cycle corrects ``mean`` now: those the
        correction takes to execute and settle, then those its residual error needs to be
        confirmed: the estimate's own error and a FINE stop's scatter (one sigma), known to
        the estimate's precision with the execution's added (a large correction's residual is
        measured afresh; one more small correction, if it needs it, is not counted)."""
        u = np.clip(mean, -u_max, u_max)
        after = RestEstimate(sigma_frame)
        after.prior, after.prior_var = mean, sem**2
        after.corrected(u, 0.0 if dpm else stop_sigma)
        left = sem.copy()  # the error expected after it
        left[:3] = np.hypot(left[:3], 0.0 if dpm else stop_sigma)
        # Frames lost beside: the tracker's latency before the first frame exposed then
        # arrives; then the frames that confirm, never fewer than a decision needs.
        confirm = frames_to_confirm(left, after.prior_var, sigma_frame, fixed, tol)
        return frames_busy(u) + max(confirm, MIN_FRAMES)

    def frames_busy(u: NDArray[np.float64]) -> float:
        """Frames a correction ``u`` costs before the frames that see its end arrive: with
        DPM until they know the motion to its end (see `known_after`); without, the move,
        what a FINE move takes beside it (as last measured, the poll that sees it done
        included) and the settling; then the tracker's latency."""
        if dpm:
            busy = known_after(u, rate, servo_tau, itp, still)
        else:
            busy = move_time(u) + fine_overhead + settle_time(u)
        return (busy + latency) / frame_period

    def commanded(
        aim: tuple[NDArray[np.float64], NDArray[np.float64]],
        estimate: RestEstimate,
        mean: NDArray[np.float64],
        var: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], Callable[[int], NDArray[np.float64]]]:
        """Without DPM, the commanded pose's error: what was known of it (``aim``) and this
        landing's frames, less their stop's scatter; its mean, its variance, and its
        variance once k more frames of this landing are in (``mean``, ``var``: the landing's
        own estimate, where nothing is known of the commanded pose)."""
        m_f, v_f = estimate.frames_only()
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
        mean: NDArray[np.float64], sem: NDArray[np.float64], fixed: NDArray[np.float64], n: int
    ) -> bool:
        """Correct now: it is expected to confirm convergence sooner than more frames (without
        DPM, averaged over where the FINE stops may land: `another_stop_sooner`); or neither
        can confirm (the workpiece not yet known well enough) and the error is surely there;
        or the cap of frames is reached (correct what is left)."""
        if n >= settings.filter_length:
            return True
        wait = frames_to_confirm(mean, sem**2, sigma_frame, fixed, tol)
        cost = cost_of_correcting(mean, sem, fixed)
        if not dpm and np.isfinite(cost):
            # A FINE stop lands anywhere in the arm's scatter: weigh where this one and the
            # next may truly be, not one sigma of each. The next is aimed at the commanded
            # pose's error (this stop's own error goes with it).
            u = np.clip(aim_mean, -u_max, u_max)
            stop_cost = frames_busy(u)
            after = RestEstimate(sigma_frame)
            after.prior, after.prior_var = aim_mean, aim_var
            after.corrected(u, stop_sigma)
            beside = after.prior_var - aim_var  # the move's execution and its stop's scatter
            assert aim_after is not None  # set with the aim, without DPM

            def landing_after(k: int) -> NDArray[np.float64]:
                """The next landing's variance if k more frames first refine the aim."""
                assert aim_after is not None
                return aim_after(k) + beside

            choice = another_stop_sooner(
                mean, sem**2, after.prior_var, stop_cost, sigma_frame, fixed, tol, landing_after
            )
            if choice is not None:
                return choice
        if cost < wait:
            return True
        return bool(np.isinf(cost) and np.any(np.abs(mean) > CONFIDENCE * sem))

    tracking = dpm_tracking(link, stream, io) if dpm else contextlib.nullcontext()
    with ended_by_alarm_or_stop() as end, tracking:
        # The workpiece as averaged while teaching, for as long as the frames agree with it;
        # the frames queued since (the approach, the handshake) are read for it, not dropped.
        centroid = np.zeros(3) if taught.workpiece_centroid is None else taught.workpiece_centroid
        workpiece = StaticModelFilter(centroid, reference=taught.workpiece)
        newest = stream.latest()
        while True:
            first = stream.next_frame()
            if (W0 := first.pose("workpiece")) is not None:
                workpiece.update(W0)
            if newest is None or first.index >= newest.index:
                break
        t_start = first.t_delivery
        frame_period = 1 / stream.rate
        latency = first.t_delivery - first.t_exposure
        estimate = RestEstimate(sigma_frame)
        epoch = workpiece.epoch
        sent: NDArray[np.float64] | None = None  # a correction being executed
        e0: float | None = None  # the first estimate's size, in tolerances
        total = np.zeros(6)  # the DPM offsets of this path so far (DPM cuts beyond per path)
        t_ready = -np.inf  # frames exposed before this see the arm still moving
        # A DPM correction's execution, modelled: the frames taken while it executes, and at
        # rest after it, estimate the error it leaves (PR moves: frames at rest only).
        moving: MovingEstimate | None = None
        t_sent = -np.inf  # when the last correction was decided
        tail: ServoTail | None = None  # a large PR move's servo decay, fitted from its frames
        decide_now = False  # decide on the fit's value at the move's end
        # Without DPM: the error of the commanded pose, as distinct from the arm's. A FINE
        # stop's error is the arm's and the next move replaces it, so a correction aims at the
        # commanded pose, estimated over every landing so far (each one the commanded error
        # plus its stop's scatter) and moved exactly by each correction.
        stop_var = np.repeat([stop_sigma**2, 0.0], 3)
        aim: tuple[NDArray[np.float64], NDArray[np.float64]] = (np.zeros(6), np.full(6, np.inf))
        aim_mean, aim_var = aim
        aim_after: Callable[[int], NDArray[np.float64]] | None = None
        # What a FINE move takes beside its motion (the calls, the in-position wait, the
        # controller's settling, the poll that sees it done): the cell's figure until one
        # move has measured it.
        fine_overhead = fine_settle + frame_period
        rate = ramp_lag / servo_tau  # DPM's rate limit per axis
        still = SETTLED * np.repeat([float(tol[:3].min()), float(tol[3:].min())], 3)
        for t, frame, T_C_T, T_C_W in timed_frames(stream, t_start, settings.timeout, log):
            W = None if T_C_W is None else workpiece.update(T_C_W)  # at rest throughout
            e = None if T_C_T is None or W is None else cycle_error(T_C_T, W, taught, R_C_U)
            if workpiece.epoch != epoch:
                # The workpiece moved, or left the taught average: what was measured
                # against the old estimate of it no longer counts.
                estimate, epoch = RestEstimate(sigma_frame), workpiece.epoch
                if moving is not None:
                    moving.clear(forget_prior=True)
                tail = None
                aim = (np.zeros(6), np.full(6, np.inf))
            if sent is not None:
                # Executing: poll once a frame; once done, wait out the settling, unless
                # the model of the motion takes the frames.
                done = link.dpm_consumed() if dpm else link.motion_done()
                if moving is not None and not moving.as_modelled(frame.t_delivery, done):
                    # Not executed as modelled (a joint at its speed limit, say): what
                    # was known before it still holds; wait the motion out.
                    estimate = RestEstimate(sigma_frame)
                    estimate.prior, estimate.prior_var = moving.prior
                    moving = None
                if not done:
                    if moving is not None and e is not None:
                        moving.add(frame.t_exposure, e)
                    if tail is not None and e is not None:
                        tail.add(frame.t_exposure, e)
                    continue
                t_ready = frame.t_delivery + settle_time(sent)
                if not dpm:  # what the move took beside its motion: calls, FINE, polling
                    fine_overhead = max(frame.t_delivery - t_sent - move_time(sent), 0.0)
                sent = None
                if tail is not None:
                    # Where the move ended but for the FINE stop's scatter, which the
                    # frames at rest will measure: what they start from, and enough to
                    # decide on now when another move is sure anyway.
                    fitted = tail.value()
                    tail = None
                    if fitted is not None:
                        aim = fitted  # the commanded pose's error: where the move ended
                        estimate = RestEstimate(sigma_frame)
                        estimate.prior, estimate.prior_var = fitted[0], fitted[1] + stop_var
                        decide_now = True
            if e is None:
                continue  # no decision on a frame without both models
            if decide_now:
                decide_now = False
                mean, sem = estimate.value()
                var, n = sem**2, 0
            elif moving is not None:
                moving.add(frame.t_exposure, e)
                if moving.n_known < MIN_FRAMES:
                    continue  # part of the arm's remaining motion still unmodelled
                mean, var = moving.value()
                n = moving.n_known
            else:
                if frame.t_exposure < t_ready:
                    continue  # no decision on a moving arm
                estimate.add(e)
                if estimate.frames < MIN_FRAMES:
                    continue
                mean, sem = estimate.value()
                var, n = sem**2, estimate.frames
            # Every sample shares the workpiece's averaged rotation: its error, through the
            # lever to the TCP, does not average out over the samples.
            w_sem = workpiece.rotation_sem()
            sem = np.sqrt(var + np.repeat([lever_w * w_sem, w_sem], 3) ** 2)
            aim_mean, aim_var, aim_after = mean, var, None
            if not dpm:
                aim_mean, aim_var, aim_after = commanded(aim, estimate, mean, var)
            u = np.zeros(6)
            # Where the tool truly is against where it was taught: the measured error and
            # the taught relation's own error, which no frame of the cycle can see.
            sigma_taught = taught.sigma(workpiece.holds_reference)
            scaled = float((np.abs(mean) / tol).max())
            e0 = scaled if e0 is None else e0
            confirmed = np.all(np.abs(mean) + CONFIDENCE * np.hypot(sem, sigma_taught) <= tol)
            t_in_tol = (t if t_in_tol is None else t_in_tol) if confirmed else None
            if t_in_tol is not None:  # converged once confirmed inside for the dwell
                if t - t_in_tol >= settings.dwell - 1e-9:
                    reason = "converged"
            elif scaled > settings.divergence * max(e0, 1.0):
                reason = f"diverged: error grew to {scaled:.1f} tolerances"
            elif should_correct(mean, sem, sigma_taught, n):
                refuse_unreachable(link, log, mean)
                u = np.clip(mean if dpm else aim_mean, -u_max, u_max)
                applied = total.copy()  # the offsets on this path before this one
                if dpm:  # within what DPM still allows on this path
                    u = np.clip(u, -u_max - total, u_max - total)
                    total += u
                log.estimate(t, mean, u)  # recorded as estimated, before the correction
                send(u)
                # What is known now, moved by the correction and made uncertain by its
                # execution, is what the frames after it start from.
                estimate = RestEstimate(sigma_frame)
                estimate.prior, estimate.prior_var = (mean, var) if dpm else (aim_mean, aim_var)
                estimate.corrected(u, 0.0 if dpm else stop_sigma)
                if not dpm:  # the commanded pose moved by the correction, to its execution
                    aim = (estimate.prior, estimate.prior_var - stop_var)
                sent, moving, t_sent = u, None, frame.t_delivery
                if dpm:
                    # Applied from the next interpolation period: a quarter period after
                    # sending, give or take one (the write's transit, the period's phase;
                    # a servo updated once a period leads a continuous one by up to one).
                    t_begin = frame.t_delivery + itp / 4
                    prior = (estimate.prior, estimate.prior_var)
                    moving = begin(u, t_begin, prior, applied)
                elif EXECUTION * np.linalg.norm(u[:3]) >= stop_sigma:
                    # A move large enough that its execution error, not the FINE stop's
                    # scatter, is what it leaves: its servo tail tells where it ends.
                    # The profile ends its planned duration after the calls that start
                    # it and the next period (two periods, late rather than early).
                    t_end = frame.t_delivery + move_time(u) + 2 * itp
                    tail = ServoTail(t_end, servo_tau, sigma_frame)
                continue
            log.estimate(t, mean, u)
            if reason != "timeout":
                break
    return log.result(end.reason or reason, t_in_tol, mean)
