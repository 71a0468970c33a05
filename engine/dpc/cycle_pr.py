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
from engine.dpc.error import TaughtPose, catch_up
from engine.dpc.loop import (
    CycleLog,
    Judge,
    Observer,
    PairEstimate,
    StopRequest,
    ended_by_alarm_or_stop,
    judged,
    move_pr_and_wait,
    pause,
    refuse_unreachable,
    timed_frames,
)
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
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
    stop: StopRequest | None = None,
) -> CycleResult:
    """Run one correction cycle by position register (same arguments as `run_dpm_cycle`)."""
    settings.check_loop(u_max, stream.rate)  # before anything moves
    pid = Pid(settings.gains, u_max)
    estimate, judge = PairEstimate(settings, taught, R_C_U), Judge(settings)
    log = CycleLog(observer, stop)
    catch_up(stream)
    t_start = stream.next_frame().t_delivery
    t_prev: float | None = None
    e = np.full(6, np.nan)
    reason = "timeout"
    with ended_by_alarm_or_stop() as end:
        for t, _frame, T_C_T, T_C_W in timed_frames(stream, t_start, settings.timeout, log):
            step = judged(estimate, judge, t, T_C_T, T_C_W)
            if step is None:
                continue
            e, verdict, inside = step
            u = np.zeros(6)
            if verdict is not None:
                reason = verdict
            elif not inside:
                refuse_unreachable(link, log, e)
                dt = t - t_prev if t_prev is not None else 1.0
                u = pid.update(e, max(dt, 1e-3))
                t_prev = t
                log.estimate(t, e, u)  # recorded as estimated, before the move
                target = apply_pose_error(link.read_pose(), u, np.eye(3))
                move_pr_and_wait(link, stream, PR_INDEX, target, settings.pr_speed)
                log.correction(u)
                pause(stream, settings.pr_settle)  # let the arm settle before measuring again
                estimate.reset()  # estimate again with the robot at rest
                continue
            log.estimate(t, e, u)
            if reason != "timeout":
                break
    return log.result(end.reason or reason, judge.t_in_tol, e)
