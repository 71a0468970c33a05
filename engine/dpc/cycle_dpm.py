"""DPC with DPM (the paper's Figure 11): offsets streamed to the controller until in tolerance.

The PC starts the TP program's tracking (DI start, waits for DO ready), then at every error
estimate computes the PID correction and writes it as a DPM offset once the previous one is
consumed; when every axis is inside its tolerance for the dwell it ends tracking (DI finish)
and waits for the robot to be at rest. A lost model holds the robot: no offset is sent on
stale data, the filters start again, and the cycle resumes or times out.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.control import Pid
from engine.dpc.error import TaughtPose, catch_up, cycle_error
from engine.dpc.result import CycleRecord, CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import ControllerAlarm, RobotError
from engine.interfaces import RobotLink, TrackerStream

# Called at every estimate; returns named quantities to record beside the measurement (the
# simulation's ground truth: the true error and the true tool pose).
Observer = Callable[[], dict[str, NDArray[np.float64]]]


def _wait_signal(
    link: RobotLink, stream: TrackerStream, n: int, value: bool, timeout: float
) -> None:
    """Poll DO[n] once per tracker frame until it reads ``value``."""
    t0 = stream.next_frame().t_delivery
    while link.get_do(n) != value:
        if stream.next_frame().t_delivery - t0 > timeout:
            raise RobotError(f"DO[{n}] did not become {value} within {timeout} s")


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
        observer: Called at each estimate to record the true error (simulation).
    """
    tol = settings.tolerance
    pid = Pid(settings.gains, u_max)
    f_tool, f_work = settings.make_filter(), settings.make_filter()
    record = CycleRecord()
    link.set_di(io.di_finish, False)
    link.set_di(io.di_start, True)
    _wait_signal(link, stream, io.do_ready, True, timeout=2.0)
    catch_up(stream)
    t_start = stream.next_frame().t_delivery
    t_prev: float | None = None
    t_in_tol: float | None = None
    e0_norm: float | None = None
    corrections = 0
    max_offset = np.zeros(6)
    e = np.full(6, np.nan)
    reason = "timeout"
    try:
        while True:
            frame = stream.next_frame()
            t = frame.t_delivery - t_start
            if t > settings.timeout:
                break
            T_C_T, T_C_W = frame.pose("tool"), frame.pose("workpiece")
            if T_C_T is None or T_C_W is None:  # hold: nothing is sent on stale data
                f_tool.reset()
                f_work.reset()
                t_in_tol = None
                continue
            est_T, est_W = f_tool.update(T_C_T), f_work.update(T_C_W)
            if est_T is None or est_W is None:
                continue
            e = cycle_error(est_T, est_W, taught, R_C_U)
            scaled = np.abs(e) / tol
            e0_norm = float(scaled.max()) if e0_norm is None else e0_norm
            inside = bool(np.all(np.abs(e) <= tol))
            t_in_tol = (t if t_in_tol is None else t_in_tol) if inside else None
            u = np.zeros(6)
            if t_in_tol is not None and t - t_in_tol >= settings.dwell - 1e-9:
                reason = "converged"
            elif scaled.max() > settings.divergence * max(e0_norm, 1.0):
                reason = f"diverged: error grew to {scaled.max():.1f} tolerances"
            elif link.dpm_consumed():
                dt = t - t_prev if t_prev is not None else 1.0 / stream.rate
                u = pid.update(e, max(dt, 1e-3))
                if not inside:
                    link.dpm_write(u)
                    corrections += 1
                    max_offset = np.maximum(max_offset, np.abs(u))
                t_prev = t
            record.t.append(t)
            record.error.append(e)
            record.offset.append(u)
            if observer is not None:
                record.observe(observer())
            if reason != "timeout":
                break
    except ControllerAlarm as alarm:
        reason = f"alarm {alarm.code}: {alarm.message}"
    finally:
        if link.alarm() is None:
            link.set_di(io.di_finish, True)
            _wait_signal(link, stream, io.do_ready, False, timeout=5.0)
        link.set_di(io.di_start, False)
        link.set_di(io.di_finish, False)
    converged = reason == "converged"
    return CycleResult(
        converged, reason, t_in_tol if converged else None, corrections, e, max_offset, record
    )
