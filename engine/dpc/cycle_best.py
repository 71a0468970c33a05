"""The project's faster cycle with DPM: a correction at every frame from a Kalman estimate
that knows the corrections in flight (`engine.filters.kalman`).

Where the paper waits for a block of 10 frames and corrects part of the error, this cycle
fuses every frame, corrects the whole remaining error as fast as the DPM limits allow, and
declares convergence only when the estimate is well inside the tolerance, certain, and the
robot has executed every correction: so it is both faster and right more often.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.dpc.error import TaughtPose, catch_up, cycle_error
from engine.dpc.loop import CycleLog, Observer, dpm_tracking, refuse_unreachable, timed_frames
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import ControllerAlarm
from engine.filters.kalman import CorrectionAwareKalman
from engine.interfaces import RobotLink, TrackerStream

MARGIN = 0.5  # converge when the estimate is within this fraction of the tolerance ...
CERTAINTY = 0.2  # ... with a standard deviation below this fraction of it
DEADBAND = 0.25  # no correction for errors below this fraction of the tolerance


def run_dpm_cycle_best(
    link: RobotLink,
    stream: TrackerStream,
    taught: TaughtPose,
    R_C_U: NDArray[np.float64],
    settings: DpcSettings,
    io: IoMap,
    u_max: NDArray[np.float64],
    kalman: CorrectionAwareKalman,
    *,
    observer: Observer | None = None,
) -> CycleResult:
    """Run one correction cycle with DPM and the correction-aware estimate.

    Args: as `engine.dpc.cycle_dpm.run_dpm_cycle`, with ``u_max`` the largest correction per
    frame and axis, and ``kalman`` the estimator (its noise levels and the arm's response).
    """
    tol = settings.tolerance
    log = CycleLog(observer)
    t_in_tol: float | None = None
    e0: float | None = None
    x = np.full(6, np.nan)
    reason = "timeout"
    with dpm_tracking(link, stream, io):
        catch_up(stream)
        t_start = stream.next_frame().t_delivery
        try:
            for t, frame, T_C_T, T_C_W in timed_frames(stream, t_start, settings.timeout):
                if T_C_T is None or T_C_W is None:  # hold: no correction on stale data
                    t_in_tol = None
                    continue
                x = kalman.measure(frame.t_exposure, cycle_error(T_C_T, T_C_W, taught, R_C_U))
                if e0 is None:
                    refuse_unreachable(link, x)  # before the first correction
                scaled = float((np.abs(x) / tol).max())
                e0 = scaled if e0 is None else e0
                done = (
                    scaled <= MARGIN
                    and bool(np.all(kalman.sigma <= CERTAINTY * tol))
                    and kalman.settled(frame.t_delivery)
                )
                t_in_tol = (t if t_in_tol is None else t_in_tol) if done else None
                u = np.zeros(6)
                if t_in_tol is not None and t - t_in_tol >= settings.dwell - 1e-9:
                    reason = "converged"
                elif scaled > settings.divergence * max(e0, 1.0):
                    reason = f"diverged: error grew to {scaled:.1f} tolerances"
                elif scaled > DEADBAND and link.dpm_consumed():
                    u = np.clip(x, -u_max, u_max)
                    link.dpm_write(u)
                    kalman.command(frame.t_delivery, u)
                    log.correction(u)
                log.estimate(t, x, u)
                if reason != "timeout":
                    break
        except ControllerAlarm as alarm:
            reason = f"alarm {alarm.code}: {alarm.message}"
    return log.result(reason, t_in_tol, x)
