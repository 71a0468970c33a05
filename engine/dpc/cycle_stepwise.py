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
3. otherwise, as soon as the error is known to a fraction of itself, sends the whole of it in
   one correction (one DPM offset, executed at the schedule's full rate, or one PR move),
   waits until it is executed and the arm has settled, and starts again.

So the time goes into moving and into the few frames the statistics need, not into fixed
blocks; and "converged" means the true error is inside the tolerance with high probability.
"""

from __future__ import annotations

import contextlib

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.dpc.cycle_pr import PR_INDEX
from engine.dpc.error import TaughtPose, catch_up, cycle_error
from engine.dpc.loop import (
    CycleLog,
    Observer,
    dpm_tracking,
    move_pr_and_wait,
    pause,
    timed_frames,
    wait_until,
)
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import ControllerAlarm
from engine.filters.static_model import StaticModelFilter
from engine.geometry import apply_pose_error
from engine.interfaces import RobotLink, TrackerStream

CONFIDENCE = 3.0  # k: converged when |mean| + k·sem <= tolerance on every axis
MIN_FRAMES = 2  # at rest, before any decision
PRECISION = 0.2  # correct once the error is known to this fraction of the tolerance ...
COARSE = 0.2  # ... or, for a large error, to this fraction of itself
OUTSIDE = 0.5  # and only if it is surely beyond this fraction of the tolerance
SETTLED = 0.5e-6  # [m] the arm is at rest once the servo lag is below this
# How well a correction is executed, as a bound: to 1 % of itself on its own axis (the
# controller's user frame is taught to 0.05–0.1°, 0.1–0.2 %, and the arm's kinematic errors
# add a few 0.1 % over a small move), and a rotation moves the TCP by up to 1 mm per radian
# (the controller's tool frame is taught to 0.2–0.3 mm). A 0.1 mm correction is thus known to
# 1 µm, and what was measured before it still counts; a 20 mm one is not, and starts afresh.
EXECUTION = 0.01
ROTATION_LEVER = 1e-3  # [m/rad]


class RestEstimate:
    """Per-axis estimate of the error while the robot is at rest, carried over corrections.

    The frames since the robot came to rest give a mean and its standard error (the sample
    scatter, never below ``floor``, the tracker's known noise of one frame); what was known
    before the last correction, moved by the correction and made uncertain by its execution,
    is combined with them by inverse variance.
    """

    def __init__(self, floor: NDArray[np.float64]) -> None:
        self.floor = floor
        self.samples: list[NDArray[np.float64]] = []
        self.prior = np.zeros(6)
        self.prior_var = np.full(6, np.inf)

    def add(self, e: NDArray[np.float64]) -> None:
        self.samples.append(e)

    @property
    def frames(self) -> int:
        return len(self.samples)

    def value(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The error and its standard error per axis (the prior alone before any frame)."""
        if not self.samples:
            return self.prior.copy(), np.sqrt(self.prior_var)
        Z = np.array(self.samples)
        n = len(Z)
        sd = Z.std(axis=0, ddof=1) if n > 2 else self.floor
        var = (np.maximum(sd, self.floor) ** 2) / n
        w = 1 / var
        w_p = np.where(np.isfinite(self.prior_var), 1 / self.prior_var, 0.0)
        mean = (Z.mean(axis=0) * w + self.prior * w_p) / (w + w_p)
        return mean, 1 / np.sqrt(w + w_p)

    def corrected(self, u: NDArray[np.float64], stop_sigma: float = 0.0) -> None:
        """A correction ``u`` was executed: what was known moves by it, made uncertain by its
        execution and by ``stop_sigma``, the position scatter of a FINE stop [m] (a move
        ends somewhere new within the arm's repeatability); new frames follow."""
        mean, sem = self.value()
        execution = EXECUTION * np.abs(u)
        execution[:3] += ROTATION_LEVER * float(np.abs(u[3:]).max())
        execution[:3] = np.hypot(execution[:3], stop_sigma)
        self.prior, self.prior_var = mean - u, sem**2 + execution**2
        self.samples = []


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
    stop_sigma: float = 0.0,
    observer: Observer | None = None,
) -> CycleResult:
    """Run the stepwise cycle in ``settings.mode`` (``dpm`` or ``pr``).

    Args:
        u_max: Largest single correction per axis (the DPM per-path limits).
        sigma_frame: The tracker's noise of one frame's error, per axis (a floor for the
            scatter, so two equal frames never look certain).
        settle: Wait after a correction is executed before measuring again [s].
        servo_tau: The arm's servo time constant [s]: after a DPM correction the cycle waits
            until the lag has decayed (``settle`` is the wait after a PR move's FINE).
        lever: Distance that turns a rotation into a displacement of the arm [m] (the reach).
        ramp_lag: The servo lag behind a correction executed at the DPM's full rate, per axis
            (rate × servo time constant) [m, rad].
        stop_sigma: Per-axis position scatter of a FINE stop [m] (the arm's repeatability,
            ISO RP over 3.62 for a 3-D Gaussian): a PR move's end is known only to this.
        Others: as `engine.dpc.cycle_dpm.run_dpm_cycle`.
    """
    tol = settings.tolerance
    log = CycleLog(observer)
    dpm = settings.mode == "dpm"
    lever_w = taught.lever()
    t_in_tol: float | None = None
    mean = np.full(6, np.nan)
    reason = "timeout"

    def correct(u: NDArray[np.float64]) -> None:
        """Send one full correction, wait until executed and the arm has settled."""
        if dpm:
            wait_until(stream, link.dpm_consumed)
            link.dpm_write(u)
            wait_until(stream, link.dpm_consumed)
        else:
            target = apply_pose_error(link.read_pose(), u, np.eye(3))
            move_pr_and_wait(link, stream, PR_INDEX, target, settings.pr_speed)
        log.correction(u)
        # The servo still lags its command by at most the correction itself (or the
        # rate-limited ramp's lag): wait until that has decayed below SETTLED.
        lagging = np.minimum(np.abs(u), ramp_lag)
        lag = float(lagging[:3].max() + lever * lagging[3:].max())
        pause(stream, settle if not dpm else servo_tau * np.log(max(lag, SETTLED) / SETTLED))

    with dpm_tracking(link, stream, io) if dpm else contextlib.nullcontext():
        catch_up(stream)
        t_start = stream.next_frame().t_delivery
        estimate = RestEstimate(sigma_frame)
        # The workpiece as averaged while teaching, for as long as the frames agree with it.
        centroid = np.zeros(3) if taught.workpiece_centroid is None else taught.workpiece_centroid
        workpiece = StaticModelFilter(centroid, reference=taught.workpiece)
        try:
            for t, _frame, T_C_T, T_C_W in timed_frames(stream, t_start, settings.timeout):
                if T_C_T is None or T_C_W is None:
                    continue  # no decision on a frame without both models
                estimate.add(cycle_error(T_C_T, workpiece.update(T_C_W), taught, R_C_U))
                if estimate.frames < MIN_FRAMES:
                    continue
                mean, sem = estimate.value()
                # Every sample shares the workpiece's averaged rotation: its error, through the
                # lever to the TCP, does not average out over the samples.
                w_sem = workpiece.rotation_sem()
                sem = np.sqrt(sem**2 + np.repeat([lever_w * w_sem, w_sem], 3) ** 2)
                u = np.zeros(6)
                # Where the tool truly is against where it was taught: the measured error and
                # the taught relation's own error, which no frame of the cycle can see.
                sigma_taught = taught.sigma(workpiece.holds_reference)
                if np.all(np.abs(mean) + CONFIDENCE * np.hypot(sem, sigma_taught) <= tol):
                    t_in_tol = t
                    reason = "converged"
                elif (
                    # Correct an error known to be well outside (not noise to average away)...
                    np.any(np.abs(mean) - CONFIDENCE * sem > OUTSIDE * tol)
                    and np.all(sem <= np.maximum(PRECISION * tol, COARSE * np.abs(mean)))
                ) or estimate.frames >= settings.filter_length:  # ... or what is left at the cap
                    u = np.clip(mean, -u_max, u_max)
                    log.estimate(t, mean, u)  # recorded as estimated, before the correction
                    correct(u)
                    estimate.corrected(u, 0.0 if dpm else stop_sigma)
                    continue
                log.estimate(t, mean, u)
                if reason != "timeout":
                    break
        except ControllerAlarm as alarm:
            reason = f"alarm {alarm.code}: {alarm.message}"
    return log.result(reason, t_in_tol, mean)
