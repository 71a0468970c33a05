"""The simulation's implementations of the robot link and the tracker stream.

Every robot-link call takes the controller's PC-side latency on the simulation clock: the
request reaches the controller after half of it, the reply comes back after the other half,
while the robot and the tracker go on.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from engine.errors import ControllerAlarm, RobotError, TrackerError, TrackerTimeout
from engine.sim.cell import SimCell
from engine.tracker.frame import TrackerFrame

R = TypeVar("R")


def check_signal(n: object, kind: str) -> None:
    """A signal number DI[n] / DO[n] the controller has, or RobotError."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= N_SIGNALS:
        raise RobotError(f"{kind}[{n!r}] invalid; allowed integers 1..{N_SIGNALS}")


N_SIGNALS = 1024  # digital signals addressable on the controller (DI[1..1024], DO[1..1024])


class SimRobotLink:
    """`engine.interfaces.RobotLink` on a `SimCell`."""

    def __init__(self, cell: SimCell) -> None:
        self.cell = cell
        self.ctl = cell.controller
        self.latency = cell.spec.controller.pc_latency

    def _call(self, fn: Callable[[], R]) -> R:
        self.cell.advance(self.latency / 2)
        try:
            return fn()
        finally:
            self.cell.advance(self.latency / 2)

    def set_user_frame(self, n: int, T_B_U: NDArray) -> None:
        self._call(lambda: self.ctl.set_user_frame(n, T_B_U))

    def set_tool_frame(self, n: int, T_F_T: NDArray) -> None:
        self._call(lambda: self.ctl.set_tool_frame(n, T_F_T))

    def select_frames(self, uframe: int, utool: int) -> None:
        self._call(lambda: self.ctl.select_frames(uframe, utool))

    def read_pose(self) -> NDArray:
        return self._call(self.ctl.current_pose)

    def read_joints(self) -> NDArray:
        return self._call(self.ctl.joints_fanuc)

    def check_reach(self, T_U_T: NDArray) -> str | None:
        return self._call(lambda: self.ctl.check_reach(T_U_T))

    def write_pr(self, i: int, T_U_T: NDArray) -> None:
        self._call(lambda: self.ctl.write_register(i, T_U_T))

    def move_pr(self, i: int, speed: float) -> None:
        self._call(lambda: self.ctl.move_to_register(i, speed))

    def write_pr_joints(self, i: int, joints: NDArray) -> None:
        self._call(lambda: self.ctl.write_register_joints(i, joints))

    def move_pr_joint(self, i: int, speed_fraction: float) -> None:
        self._call(lambda: self.ctl.move_joint_to_register(i, speed_fraction))

    def motion_done(self) -> bool:
        def done() -> bool:
            if self.ctl.alarm is not None:
                raise self.ctl.alarm
            return not self.ctl.moving

        return self._call(done)

    def dpm_enable(self) -> None:
        self._call(self.ctl.dpm_enable)

    def dpm_write(self, offset: NDArray) -> None:
        self._call(lambda: self.ctl.dpm_write(offset))

    def dpm_consumed(self) -> bool:
        return self._call(lambda: self.ctl.dpm.consumed)

    def dpm_disable(self) -> None:
        self._call(self.ctl.dpm_disable)

    def set_di(self, n: int, value: bool) -> None:
        check_signal(n, "DI")
        if not isinstance(value, bool | np.bool_):
            raise RobotError(f"DI[{n}] value {value!r} invalid; allowed True or False")
        self._call(lambda: self.ctl.di.__setitem__(n, bool(value)))

    def get_do(self, n: int) -> bool:
        check_signal(n, "DO")
        return self._call(lambda: self.ctl.do.get(n, False))

    def hold(self) -> None:
        self._call(self.ctl.hold)

    def alarm(self) -> ControllerAlarm | None:
        return self._call(lambda: self.ctl.alarm)

    def reset(self) -> None:
        self._call(self.ctl.reset)


class SimTrackerStream:
    """`engine.interfaces.TrackerStream` on a `SimCell`: frames in delivery order.

    A reader that falls more than the cell's queue behind loses the oldest frames; they are
    counted in ``dropped``.
    """

    def __init__(self, cell: SimCell) -> None:
        self.cell = cell
        self._next = cell.n_delivered - len(cell.frames)  # sequence number of the next read
        self.dropped = 0

    @property
    def rate(self) -> float:
        return self.cell.spec.tracker.rate

    def now(self) -> float:
        """The simulation's clock [s]: the PC's, on which frames are delivered."""
        return self.cell.now

    def next_frame(self, timeout: float | None = None) -> TrackerFrame:
        """Advance the simulation until the next unread frame is delivered, and return it.

        Raises:
            TrackerTimeout: None was delivered within ``timeout`` seconds (the simulation
                has advanced by that much).
            TrackerError: Every delivered frame is read and the tracker is off (no timeout).
        """
        cell = self.cell
        deadline = None if timeout is None else cell.now + timeout
        while True:
            oldest = cell.n_delivered - len(cell.frames)  # sequence number of frames[0]
            if self._next < oldest:  # fell behind the queue: those frames are gone
                self.dropped += oldest - self._next
                self._next = oldest
            if self._next < cell.n_delivered:
                frame = cell.frames[self._next - oldest]
                self._next += 1
                return frame
            if deadline is not None and cell.now >= deadline:
                raise TrackerTimeout(f"no tracker frame within {timeout:g} s")
            if not cell.tracking and not cell._in_flight:
                if deadline is not None:  # a reader with a deadline waits it out
                    cell.advance_to(deadline)
                    continue
                raise TrackerError("tracker is off: turn it on with SimCell.set_tracking(True)")
            # The next frame that will exist: in flight, or still to be exposed.
            upcoming = cell._in_flight[0].index if cell._in_flight else cell._exposures
            t = upcoming * cell.tracker.period + cell.spec.tracker.latency
            t = max(cell.now, t) + 1e-9
            cell.advance_to(t if deadline is None else min(t, deadline))

    def drain(self) -> None:
        """Skip every delivered frame (not counted as dropped: the reader chose to)."""
        self._next = max(self._next, self.cell.n_delivered)

    def latest(self) -> TrackerFrame | None:
        """The most recent delivered frame (check its ``t_exposure``: while the tracker is
        off it grows old)."""
        return self.cell.frames[-1] if self.cell.frames else None
