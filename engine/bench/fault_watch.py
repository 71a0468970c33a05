"""The watches of one fault run, from outside the cycle: the limits of the simulated DPM
channel, the corrections commanded through the link, the controller's safe state, and a
last-resort end to a run that makes no call the wrappers' watchdog sees."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import DpmLimits, IoMap
from engine.faults import Hang
from engine.geometry import pose_error
from engine.robot.controller import SimController
from engine.robot.dpm import DpmChannel

EPS = 1e-9  # relative slack of the limit comparisons (sums of floating-point offsets)


class WatchedChannel(DpmChannel):
    """The simulated DPM channel, every applied step and the path's total checked against
    the cell's limits (installed in the controller before the cycle, in the same state)."""

    def __init__(self, limits: DpmLimits) -> None:
        super().__init__(limits)
        self.violations: set[str] = set()

    def consume(self) -> NDArray[np.float64] | None:
        step = super().consume()
        if step is not None:
            limits = self.limits  # the cell's, whatever the channel applies
            if np.any(np.abs(step) > limits.per_itp * (1 + EPS)):
                self.violations.add("DPM step beyond the per-ITP limit")
            if np.any(np.abs(self.total) > limits.per_path * (1 + EPS)):
                self.violations.add("DPM path total beyond the per-path limit")
        return step


class Commands:
    """The corrections a cycle commanded through the link (a `LinkObserver`): each DPM write
    and PR correction against the per-path limit, and their extent from the cycle's start
    (DPM offsets summed; a PR target against the pose at the start) per axis."""

    def __init__(self, ctl: SimController, per_path: NDArray[np.float64]) -> None:
        self.ctl = ctl
        self.per_path = per_path
        self.T_start = ctl.current_pose()
        self.dpm_sum = np.zeros(6)
        self.extent = np.zeros(6)  # the largest commanded correction from the start, per axis
        self.limits: set[str] = set()

    def __call__(self, name: str, args: tuple[Any, ...]) -> None:
        if name == "dpm_write":
            u = np.asarray(args[0], dtype=np.float64)
            self.dpm_sum = self.dpm_sum + u
            self._commanded(u, self.dpm_sum, "DPM write")
        elif name == "write_pr":
            T = np.asarray(args[1], dtype=np.float64)
            here = pose_error(self.ctl.current_pose(), T, np.eye(3))
            self._commanded(here, pose_error(self.T_start, T, np.eye(3)), "PR correction")

    def _commanded(self, step: NDArray[np.float64], total: NDArray[np.float64], what: str) -> None:
        if np.any(np.abs(step) > self.per_path * (1 + EPS)):
            self.limits.add(f"{what} beyond the per-path limit")
        self.extent = np.maximum(self.extent, np.abs(total))


def unsafe_state(ctl: SimController, io: IoMap, *, pc_inputs: bool = True) -> tuple[str, ...]:
    """What of the safe state the controller is not in: DPM tracking off, no move in flight,
    no DPM offset pending, the TP program's handshake cleared (with ``pc_inputs``, the DIs
    the PC sets too: only the PC can clear them, which it cannot with the link down)."""
    checks = (
        ("DPM tracking on", ctl.dpm.enabled),
        ("move in flight", ctl.moving),
        ("DPM offset pending", ctl.dpm.enabled and not ctl.dpm.consumed),
        ("DI start on", pc_inputs and ctl.di.get(io.di_start, False)),
        ("DI finish on", pc_inputs and ctl.di.get(io.di_finish, False)),
        ("DO ready on", ctl.do.get(io.do_ready, False)),
    )
    return tuple(name for name, bad in checks if bad)


@contextmanager
def last_resort(seconds: float) -> Iterator[None]:
    """A `Hang` by SIGALRM after ``seconds`` of wall clock, for a loop that makes no call the
    watchdog sees (only in the main thread, where signals are delivered)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def fire(signum: int, frame: object) -> None:
        raise Hang(f"no end after {seconds:g} s of wall clock (no boundary call seen)")

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
