"""What every correction cycle shares: the TP program's tracking handshake and the log of a
cycle (its time series, corrections, largest offset, and the result it makes)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.dpc.error import TaughtPose, cycle_error
from engine.dpc.result import CycleRecord, CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import ControllerAlarm, DpcError, InputError, RobotError
from engine.geometry import apply_pose_error
from engine.interfaces import RobotLink, TrackerStream
from engine.tracker.frame import TrackerFrame

# The TP program answers a handshake signal within a few interpolation periods; 2 s is far
# beyond that and still short enough for an operator waiting on it.
HANDSHAKE_TIMEOUT = 2.0

# Called at every estimate with its time [s since the cycle's start], the measured error and
# the correction it led to (x, y, z [m], w, p, r [rad]); returns named quantities to record
# beside them (the simulation's ground truth: the true error and the true tool pose). A live
# display takes its rows from here.
Observer = Callable[
    [float, NDArray[np.float64], NDArray[np.float64]], dict[str, NDArray[np.float64]]
]


class StopRequest(Protocol):
    """The operator's Stop (a `threading.Event` is one): a cycle ends at the next frame after
    it is set, DPM tracking ended as at any end; a move already sent completes (E-STOP, the
    controller's SRVO-001, is what halts motion at once)."""

    def is_set(self) -> bool: ...


class CycleStopped(DpcError):
    """A cycle ended at the operator's Stop."""


@dataclass
class Ending:
    """Why an exception ended a cycle (`ended_by_alarm_or_stop`); None if none did."""

    reason: str | None = None


@contextmanager
def ended_by_alarm_or_stop() -> Iterator[Ending]:
    """The block is a cycle's body: a controller alarm (an E-STOP among them, also in the
    tracking handshake) or the operator's Stop ends it, and becomes its reason."""
    end = Ending()
    try:
        yield end
    except ControllerAlarm as alarm:
        end.reason = f"alarm {alarm.code}: {alarm.message}"
    except CycleStopped as stopped:
        end.reason = str(stopped)


def wait_signal(
    link: RobotLink, stream: TrackerStream, n: int, value: bool, timeout: float
) -> None:
    """Poll DO[n] once per tracker frame until it reads ``value``.

    Raises:
        ControllerAlarm: It did not, and the controller is in alarm (which stops its program).
        RobotError: It did not within ``timeout`` seconds.
    """
    t0 = stream.next_frame().t_delivery
    while link.get_do(n) != value:
        if stream.next_frame().t_delivery - t0 > timeout:
            alarm = link.alarm()
            if alarm is not None:  # an E-STOP, say: the TP program will never answer
                raise alarm
            raise RobotError(f"DO[{n}] did not become {value} within {timeout} s")


@contextmanager
def dpm_tracking(link: RobotLink, stream: TrackerStream, io: IoMap) -> Iterator[None]:
    """DPM tracking for the duration of the block: DI start, wait for DO ready; at the end DI
    finish and wait until tracking has ended at rest (skipped after an alarm, which ends it)."""
    try:
        link.set_di(io.di_finish, False)
        link.set_di(io.di_start, True)
        wait_signal(link, stream, io.do_ready, True, timeout=HANDSHAKE_TIMEOUT)
        yield
    finally:
        # End tracking whatever happened, without hiding the error that brought us here.
        try:
            if link.alarm() is None:
                link.set_di(io.di_finish, True)
                wait_signal(link, stream, io.do_ready, False, timeout=HANDSHAKE_TIMEOUT)
        except DpcError:
            pass  # the signals are cleared below; the original error, if any, propagates
        finally:
            link.set_di(io.di_start, False)
            link.set_di(io.di_finish, False)


class CycleLog:
    """The bookkeeping of one cycle."""

    def __init__(self, observer: Observer | None, stop: StopRequest | None = None) -> None:
        self.record = CycleRecord()
        self.observer = observer
        self.stop = stop  # the operator's Stop: the cycle ends at the next frame
        self.corrections = 0
        self.max_offset = np.zeros(6)
        self.lost: str | None = None  # why the last frame had a model lost, if it had

    def stopped(self) -> None:
        """Raise `CycleStopped` once the operator's Stop is set."""
        if self.stop is not None and self.stop.is_set():
            raise CycleStopped("stopped by the operator")

    def seen(self, frame: TrackerFrame) -> None:
        """A frame was read: remember which model it lost, and why (for the result)."""
        lost = [
            f"{name} lost ({frame.models[name].lost_reason})"
            for name in ("tool", "workpiece")
            if frame.pose(name) is None
        ]
        self.lost = "; ".join(lost) or None

    def correction(self, u: NDArray[np.float64]) -> None:
        """A correction ``u`` was sent."""
        self.corrections += 1
        self.max_offset = np.maximum(self.max_offset, np.abs(u))

    def estimate(self, t: float, error: NDArray[np.float64], u: NDArray[np.float64]) -> None:
        """One row of the time series: the estimate at ``t`` and the correction it led to."""
        self.record.t.append(t)
        self.record.error.append(np.array(error, dtype=np.float64))
        self.record.offset.append(np.array(u, dtype=np.float64))
        if self.observer is not None:
            self.record.observe(self.observer(t, self.record.error[-1], self.record.offset[-1]))

    def result(
        self, reason: str, t_in_tol: float | None, error: NDArray[np.float64]
    ) -> CycleResult:
        if reason == "timeout" and self.lost is not None:
            reason = f"timeout: {self.lost}"  # held to the end on a lost model
        converged = reason == "converged"
        return CycleResult(
            converged,
            reason,
            t_in_tol if converged else None,
            self.corrections,
            error,
            self.max_offset,
            self.record,
        )


def timed_frames(
    stream: TrackerStream, t_start: float, timeout: float, log: CycleLog | None = None
) -> Iterator[tuple[float, TrackerFrame, NDArray[np.float64] | None, NDArray[np.float64] | None]]:
    """The cycle's frames until ``timeout``: time since the start [s], the frame, and the
    tool's and the workpiece's poses in C (None where a model is lost; ``log`` keeps why)."""
    while True:
        frame = stream.next_frame()
        t = frame.t_delivery - t_start
        if t > timeout:
            return
        if log is not None:
            if log.stop is not None and log.stop.is_set():
                raise CycleStopped("stopped by the operator")
            log.seen(frame)
        yield t, frame, frame.pose("tool"), frame.pose("workpiece")


class Judge:
    """Convergence and divergence of a cycle's successive error estimates: converged when
    every axis has been inside its tolerance for the dwell, diverged when the error has grown
    to ``divergence`` times its first size (in tolerances)."""

    def __init__(self, settings: DpcSettings) -> None:
        self.tol = settings.tolerance
        self.dwell = settings.dwell
        self.divergence = settings.divergence
        self.e0: float | None = None
        self.t_in_tol: float | None = None  # since when the estimates are inside

    def reset(self) -> None:
        """A lost model: the dwell starts again."""
        self.t_in_tol = None

    def __call__(self, t: float, e: NDArray[np.float64]) -> tuple[str | None, bool]:
        """The verdict on the estimate ``e`` at ``t`` (or None to go on), and whether it is
        inside the tolerance."""
        scaled = float((np.abs(e) / self.tol).max())
        self.e0 = scaled if self.e0 is None else self.e0
        inside = bool(np.all(np.abs(e) <= self.tol))
        self.t_in_tol = (t if self.t_in_tol is None else self.t_in_tol) if inside else None
        if self.t_in_tol is not None and t - self.t_in_tol >= self.dwell - 1e-9:
            return "converged", inside
        if scaled > self.divergence * max(self.e0, 1.0):
            return f"diverged: error grew to {scaled:.1f} tolerances", inside
        return None, inside


class PairEstimate:
    """The filtered error from the tool and the workpiece, each through its own filter."""

    def __init__(
        self, settings: DpcSettings, taught: TaughtPose, R_C_U: NDArray[np.float64]
    ) -> None:
        self.tool, self.work = settings.make_filter(), settings.make_filter()
        self.taught, self.R_C_U = taught, R_C_U

    def reset(self) -> None:
        self.tool.reset()
        self.work.reset()

    def update(
        self, T_C_T: NDArray[np.float64], T_C_W: NDArray[np.float64]
    ) -> NDArray[np.float64] | None:
        est_T, est_W = self.tool.update(T_C_T), self.work.update(T_C_W)
        if est_T is None or est_W is None:
            return None
        return cycle_error(est_T, est_W, self.taught, self.R_C_U)


def judged(
    estimate: PairEstimate,
    judge: Judge,
    t: float,
    T_C_T: NDArray[np.float64] | None,
    T_C_W: NDArray[np.float64] | None,
) -> tuple[NDArray[np.float64], str | None, bool] | None:
    """One frame through the filters and the verdict: (error, verdict, inside), or None while
    there is no estimate. A frame with a model lost restarts both (hold: no decision on it)."""
    if T_C_T is None or T_C_W is None:
        estimate.reset()
        judge.reset()
        return None
    e = estimate.update(T_C_T, T_C_W)
    if e is None:
        return None
    verdict, inside = judge(t, e)
    return e, verdict, inside


def refuse_unreachable(link: RobotLink, log: CycleLog, error: NDArray[np.float64]) -> None:
    """Before a cycle sends its first correction (none in ``log`` yet): the pose that corrects
    ``error`` (x, y, z [m], w, p, r [rad] in U) must be one the arm can stand at (the workpiece
    may have been moved out of reach since the pose was taught). Later corrections are small.

    Raises:
        InputError: Naming why not; nothing has been sent.
    """
    if log.corrections:
        return
    why = link.check_reach(apply_pose_error(link.read_pose(), error, np.eye(3)))
    if why is not None:
        raise InputError(
            f"the desired pose is out of the robot's reach ({why}); nothing was sent: "
            f"move the workpiece back into the work envelope or teach the pose again"
        )


def wait_until(stream: TrackerStream, condition: Callable[[], bool]) -> None:
    """Keep reading the tracker (one frame a poll) until ``condition()`` holds."""
    while not condition():
        stream.next_frame()


def pause(stream: TrackerStream, seconds: float) -> None:
    """Let ``seconds`` of frames go by unused (the arm settles), then drop what is queued, so
    the next frame read is fresh."""
    t0 = stream.next_frame().t_delivery
    while stream.next_frame().t_delivery - t0 < seconds:
        pass
    stream.drain()


def move_pr_and_wait(
    link: RobotLink, stream: TrackerStream, i: int, T_U_T: NDArray[np.float64], speed: float
) -> None:
    """Write PR[i], ``L PR[i] speed FINE``, and wait for the move while reading the tracker."""
    link.write_pr(i, T_U_T)
    link.move_pr(i, speed)
    wait_until(stream, link.motion_done)
