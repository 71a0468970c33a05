"""What every correction cycle shares: the log of a cycle (its time series, corrections,
largest offset, and the result it makes), the operator's Stop, and waits for the robot with a
deadline on the stream's clock."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from engine.dpc.result import CycleRecord, CycleResult
from engine.errors import DpcError, RobotError, TrackerTimeout
from engine.interfaces import RobotLink, TrackerStream
from engine.tracker.frame import TrackerFrame

# Called at every estimate with its time [s since the cycle's start], the measured error and
# the correction it led to (x, y, z [m], w, p, r [rad]); returns named quantities to record
# beside them (the simulation's ground truth: the true error and the true tool pose). A live
# display takes its rows from here.
Observer = Callable[
    [float, NDArray[np.float64], NDArray[np.float64]], dict[str, NDArray[np.float64]]
]
# The longest any wait for the robot may take [s]: beyond the slowest move these cells make
# (a calibration's joint move across the work envelope at a tenth of the speed, about 60 s).
MOTION_TIMEOUT = 300.0


class StopRequest(Protocol):
    """The operator's Stop (a `threading.Event` is one): a cycle ends at the next frame after
    it is set, DPM tracking ended as at any end; a move already sent completes (E-STOP, the
    controller's SRVO-001, is what halts motion at once)."""

    def is_set(self) -> bool: ...


class CycleStopped(DpcError):
    """A cycle ended at the operator's Stop."""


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


def wait_until(
    stream: TrackerStream, condition: Callable[[], bool], timeout: float = MOTION_TIMEOUT
) -> None:
    """Keep reading the tracker (one frame a poll) until ``condition()`` holds, ``timeout``
    seconds at most on the stream's clock.

    Raises:
        RobotError: It did not hold within ``timeout``.
    """
    deadline = stream.now() + timeout
    while not condition():
        left = deadline - stream.now()
        if left <= 0:
            raise RobotError(f"the robot did not get there within {timeout:g} s")
        with contextlib.suppress(TrackerTimeout):  # no frame: the deadline still counts
            stream.next_frame(timeout=left)


def wait_motion(link: RobotLink, now: Callable[[], float], timeout: float = MOTION_TIMEOUT) -> None:
    """Poll ``link.motion_done()`` until the move is complete, ``timeout`` seconds at most on
    the clock ``now`` (every poll takes the link's latency, so the clock advances).

    Raises:
        ControllerAlarm: An alarm stopped the move.
        RobotError: It did not complete within ``timeout``.
    """
    deadline = now() + timeout
    while not link.motion_done():
        if now() >= deadline:
            raise RobotError(f"the move did not complete within {timeout:g} s")


def pause(stream: TrackerStream, seconds: float) -> None:
    """Let ``seconds`` of frames go by unused (the arm settles), counted from the next frame's
    delivery, then drop what is queued, so the next frame read is fresh. The stream's clock
    bounds it too (a second beyond), whatever the frames' time stamps say."""
    deadline = stream.now() + seconds + 1.0
    t0: float | None = None
    while (left := deadline - stream.now()) > 0:
        try:
            t = stream.next_frame(timeout=left).t_delivery
        except TrackerTimeout:
            break
        t0 = t if t0 is None else t0
        if t - t0 >= seconds:
            break
    stream.drain()


def move_pr_and_wait(
    link: RobotLink,
    stream: TrackerStream,
    i: int,
    T_U_T: NDArray[np.float64],
    speed: float,
    timeout: float = MOTION_TIMEOUT,
) -> None:
    """Write PR[i], ``L PR[i] speed FINE``, and wait for the move while reading the tracker
    (``timeout`` seconds at most, then `RobotError`)."""
    link.write_pr(i, T_U_T)
    link.move_pr(i, speed)
    wait_until(stream, link.motion_done, timeout)
