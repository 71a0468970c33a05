"""DPC without DPM (the paper's Figure 12): correct a position register and move again.

At rest, the PC takes a filtered estimate of the error, and unless every axis is inside its
tolerance it reads the robot's position, shifts it by the PID correction in the user frame,
writes it to the position register and starts ``L PR[i] FINE``; it waits for the move to
finish, lets the filters start afresh on the robot at rest, and repeats.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.control import Pid
from engine.dpc.error import TaughtPose, catch_up, cycle_error
from engine.dpc.loop import CycleLog, Observer, timed_frames
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import ControllerAlarm
from engine.geometry import apply_pose_error
from engine.interfaces import RobotLink, TrackerStream

PR_INDEX = 10  # the position register the TP program moves to


def run_pr_cycle(
    link: RobotLink,
    stream: TrackerStream,
    taught: TaughtPose,
    R_C_U: NDArray[np.float64],
    settings: DpcSettings,
    u_max: NDArray[np.float64],
    *,
    observer: Observer | None = None,
) -> CycleResult:
    """Run one correction cycle by position register (same arguments as `run_dpm_cycle`)."""
    tol = settings.tolerance
    pid = Pid(settings.gains, u_max)
    f_tool, f_work = settings.make_filter(), settings.make_filter()
    log = CycleLog(observer)
    catch_up(stream)
    t_start = stream.next_frame().t_delivery
    t_prev: float | None = None
    t_in_tol: float | None = None
    e0: float | None = None
    e = np.full(6, np.nan)
    reason = "timeout"
    try:
        for t, _frame, T_C_T, T_C_W in timed_frames(stream, t_start, settings.timeout):
            if T_C_T is None or T_C_W is None:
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
            elif not inside:
                dt = t - t_prev if t_prev is not None else 1.0
                u = pid.update(e, max(dt, 1e-3))
                t_prev = t
                T_U_T = link.read_pose()
                link.write_pr(PR_INDEX, apply_pose_error(T_U_T, u, np.eye(3)))
                link.move_pr(PR_INDEX, settings.pr_speed)
                log.correction(u)
                while not link.motion_done():
                    stream.next_frame()  # the PC keeps reading the tracker while it waits
                t_done = stream.next_frame().t_delivery
                while stream.next_frame().t_delivery - t_done < settings.pr_settle:
                    pass  # let the arm settle before measuring again
                catch_up(stream)
                f_tool.reset()  # estimate again with the robot at rest
                f_work.reset()
            log.estimate(t, e, u)
            if reason != "timeout":
                break
    except ControllerAlarm as alarm:
        reason = f"alarm {alarm.code}: {alarm.message}"
    return log.result(reason, t_in_tol, e)
