"""DPC with DPM (the paper's Figure 11): offsets streamed to the controller until in tolerance.

The PC starts the TP program's tracking (DI start, waits for DO ready), then at every error
estimate computes the PID correction and writes it as a DPM offset once the previous one is
consumed; when every axis is inside its tolerance for the dwell it ends tracking (DI finish)
and waits for the robot to be at rest. A lost model holds the robot: no offset is sent on
stale data, the filters start again, and the cycle resumes or times out.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.control import Pid
from engine.dpc.error import TaughtPose, catch_up, cycle_error
from engine.dpc.loop import CycleLog, Observer, dpm_tracking, timed_frames
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import ControllerAlarm
from engine.interfaces import RobotLink, TrackerStream


def run_dpm_cycle(
    link: RobotLink,
    stream: TrackerStream,
    taught: TaughtPose,
    R_C_U: NDArray[np.float64],
    settings: DpcSettings,
    io: IoMap,
    u_max: NDArray[np.float64],
    *,
    observer: Observer | None = None,
) -> CycleResult:
    """Run one correction cycle with DPM.

    Args:
        link, stream: The robot and the tracker.
        taught: The desired tool-to-workpiece relation.
        R_C_U: The user frame's orientation in the tracker frame (from probing).
        settings: Filter, gains, tolerances, timing.
        io: Handshake signal numbers.
        u_max: Largest offset per correction and axis (the DPM schedule's limits).
        observer: Called at each estimate to record the ground truth (simulation).
    """
    tol = settings.tolerance
    pid = Pid(settings.gains, u_max)
    f_tool, f_work = settings.make_filter(), settings.make_filter()
    log = CycleLog(observer)
    t_prev: float | None = None
    t_in_tol: float | None = None
    e0: float | None = None
    e = np.full(6, np.nan)
    reason = "timeout"
    with dpm_tracking(link, stream, io):
        catch_up(stream)
        t_start = stream.next_frame().t_delivery
        try:
            for t, _frame, T_C_T, T_C_W in timed_frames(stream, t_start, settings.timeout):
                if T_C_T is None or T_C_W is None:  # hold: nothing is sent on stale data
                    f_tool.reset()
                    f_work.reset()
                    t_in_tol = None
                    continue
                est_T, est_W = f_tool.update(T_C_T), f_work.update(T_C_W)
                if est_T is None or est_W is None:
                    continue
                e = cycle_error(est_T, est_W, taught, R_C_U)
                scaled = float((np.abs(e) / tol).max())
                e0 = scaled if e0 is None else e0
                inside = bool(np.all(np.abs(e) <= tol))
                t_in_tol = (t if t_in_tol is None else t_in_tol) if inside else None
                u = np.zeros(6)
                if t_in_tol is not None and t - t_in_tol >= settings.dwell - 1e-9:
                    reason = "converged"
                elif scaled > settings.divergence * max(e0, 1.0):
                    reason = f"diverged: error grew to {scaled:.1f} tolerances"
                elif link.dpm_consumed():
                    dt = t - t_prev if t_prev is not None else 1.0 / stream.rate
                    u = pid.update(e, max(dt, 1e-3))
                    if not inside:
                        link.dpm_write(u)
                        log.correction(u)
                    t_prev = t
                log.estimate(t, e, u)
                if reason != "timeout":
                    break
        except ControllerAlarm as alarm:
            reason = f"alarm {alarm.code}: {alarm.message}"
    return log.result(reason, t_in_tol, e)
