"""DPC with DPM (the paper's Figure 11): offsets streamed to the controller until in tolerance.

The PC starts the TP program's tracking (DI start, waits for DO ready), then at every error
estimate computes the PID correction and writes it as a DPM offset, waits until the robot has
consumed it and starts the next block of frames afresh (so no estimate blends frames taken
while the arm moved); when every axis is inside its tolerance for the dwell it ends tracking
(DI finish) and waits for the robot to be at rest. A lost model holds the robot: no offset is
sent on stale data, the filters start again, and the cycle resumes or times out.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.control import Pid
from engine.dpc.error import TaughtPose, catch_up
from engine.dpc.loop import (
    CycleLog,
    Judge,
    Observer,
    PairEstimate,
    StopRequest,
    dpm_tracking,
    ended_by_alarm_or_stop,
    judged,
    refuse_unreachable,
    timed_frames,
    wait_until,
)
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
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
    stop: StopRequest | None = None,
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
    settings.check_loop(u_max, stream.rate)  # before anything moves
    pid = Pid(settings.gains, u_max)
    estimate, judge = PairEstimate(settings, taught, R_C_U), Judge(settings)
    log = CycleLog(observer, stop)
    t_prev: float | None = None
    e = np.full(6, np.nan)
    reason = "timeout"
    with ended_by_alarm_or_stop() as end, dpm_tracking(link, stream, io):
        catch_up(stream)
        t_start = stream.next_frame().t_delivery
        for t, _frame, T_C_T, T_C_W in timed_frames(stream, t_start, settings.timeout, log):
            step = judged(estimate, judge, t, T_C_T, T_C_W)  # lost: hold, send nothing
            if step is None:
                continue
            e, verdict, inside = step
            u = np.zeros(6)
            if verdict is not None:
                reason = verdict
            elif link.dpm_consumed():
                dt = t - t_prev if t_prev is not None else 1.0 / stream.rate
                u = pid.update(e, max(dt, 1e-3))
                if inside:
                    u = np.zeros(6)  # inside, not yet for the dwell: nothing is sent
                else:
                    refuse_unreachable(link, log, e)
                    link.dpm_write(u)
                    log.correction(u)
                    # The next block starts once the arm has executed this offset: frames
                    # taken while it moves would blend the old error into the next estimate.
                    wait_until(stream, link.dpm_consumed)
                    stream.drain()
                    estimate.reset()
                t_prev = t
            log.estimate(t, e, u)
            if reason != "timeout":
                break
    return log.result(end.reason or reason, judge.t_in_tol, e)
